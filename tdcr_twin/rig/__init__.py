"""The rig around the arm, as models the twin and the robot share: ``config`` (the rig's
description, configs/rig.toml: servos, inner loop, safety limits, cameras), ``ax12a`` (the
servo's facts and the model of its position loop), ``cascade`` (the inner tension PI a rig
runs and the servo-derived tendon lengths) and ``cascade_plant`` (the twin driven through that
cascade, as ``hardware.run`` drives the robot). No I/O: ``hardware`` runs them on the robot."""
