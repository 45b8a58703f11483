"""Simulation to the real robot, on top of ``tdcr_twin`` and ``hardware``: ``kinematics``
(the PCC kinematics and Jacobian against the cameras, from a hardware log), ``identify``
(the twin's uncertain parameters fitted to a log) and ``report`` (the transfer report)."""
