"""Timing benchmarks: how fast each part runs, on one core (``python -m bench.timing.NAME``)."""
