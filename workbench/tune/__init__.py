"""Tuning of the hybrid supervisor (Sec. 6.1: e1, e2, t_p) over seeded scenarios.

Modules
-------
spec
    Schema and parser of the optional ``[tuning]`` design-file section.
store
    Durable SQLite result store (one row per finished task; resume).
batch
    The only module of the project that imports dask.
objective
    Cost of one scenario evaluation from the simulator's metrics.
evaluate
    The task function run by workers (design file + seeds in, cost out).
__main__
    ``python -m workbench.tune DESIGN.toml --out DIR``.

This package imports nothing heavy on import; ``batch`` (dask) is imported
only when a job actually runs.
"""
