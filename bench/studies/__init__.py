"""Accuracy studies: the twin, the controllers and the hardware stack against references and
each other (``python -m bench.studies.NAME``)."""
