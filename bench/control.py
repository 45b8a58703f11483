"""Old path of ``python -m bench.studies.control``: ``python bench/control.py ...`` still
runs it, after a deprecation line on stderr."""

if __name__ == "__main__":
    import os.path, sys  # noqa: E401

    sys.path[0] = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))  # the checkout, as for `python -m`
    from bench.common import forward

    forward(__file__)
