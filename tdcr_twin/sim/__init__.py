"""The MuJoCo digital twin: ``model`` (MJCF generated from the robot description),
``twin`` (the physics wrapper, one reader per quantity) and ``render`` (offscreen videos
and shape plots)."""
