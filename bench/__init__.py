"""Benchmarks and studies of the twin, its controllers and the hardware stack: scripts that
print a table, run from the checkout as ``python -m bench.KIND.NAME``:

    timing/     how fast: statics solves, the twin's real-time factor and rendering, the
                hardware bus cycle, DDPG learner and collection throughput
    studies/    how accurate or how good: the twin against PCC, Cosserat rods and measured
                robots, workspace reach, tracking and transfer tables, ablations
    common      what every one of them shares: the command line from its docstring, the
                footer (wall time, peak memory), the saved table (``--save``)
    pages       ``python -m bench.pages`` (``make results``): the generated blocks of
                README.md and docs/ (the measured tables from the saved tables in
                ``results/``, every command's ``--help``)

Nothing here is imported by the packages below it (docs/architecture.md).
"""
