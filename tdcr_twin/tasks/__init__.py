"""What the controllers are asked to do, and how well they do it: ``trajectories`` (the
reference paths and their lookup by name), ``plants`` (one interface over the PCC model and
the twin), ``evaluation`` (closed-loop tracking runs and their metrics) and ``benchmark``
(seeded reachable targets and paths across the workspace)."""
