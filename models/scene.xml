<!-- The rig around the arm: floor, lights and the two cameras of the real setup.
     cam_xz looks along +y at the xz plane, cam_yz along -x at the yz plane. -->
<mujoco model="tdcr_scene">
  <include file="tdcr.xml"/>
  <visual>
    <headlight ambient="0.45 0.45 0.45" diffuse="0.5 0.5 0.5" specular="0.1 0.1 0.1"/>
    <global offwidth="1280" offheight="960"/>
  </visual>
  <asset>
    <texture name="grid" type="2d" builtin="checker" width="256" height="256" rgb1="0.92 0.92 0.92" rgb2="0.82 0.82 0.84"/>
    <material name="grid" texture="grid" texrepeat="8 8"/>
  </asset>
  <worldbody>
    <light name="key" pos="0.6 -0.6 0.800" dir="-0.5 0.5 -1" diffuse="0.5 0.5 0.5" castshadow="false"/>
    <geom name="floor" type="plane" size="0.600 0.600 0.01" pos="0 0 -0.020" material="grid"/>
    <camera name="cam_xz" pos="0 -1.040 0.280" xyaxes="1 0 0 0 0 1" fovy="45"/>
    <camera name="cam_yz" pos="1.040 0 0.280" xyaxes="0 1 0 0 0 1" fovy="45"/>
    <camera name="cam_iso" pos="0.800 -0.800 0.600" xyaxes="0.707 0.707 0 -0.252 0.252 0.935" fovy="45"/>
  </worldbody>
</mujoco>
