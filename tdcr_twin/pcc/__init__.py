"""The piecewise-constant-curvature (PCC) model of the arm, NumPy and SciPy only.

- ``kinematics``: tendon lengths <-> shape, the tip, the tendon-length Jacobians;
- ``statics``: the shape for given tendon tensions (Rao et al.'s CCsub statics);
- ``inverse``: the tensions that put the tip at a target (inverse statics);
- ``sampling``: seeded tension sets over the arm's operating range.
"""
