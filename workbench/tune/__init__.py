"""Tuning of the hybrid supervisor (Sec. 6.1: e1, e2, t_p) and of the MRAC's
reference model G_m (Eq. 9) over seeded scenarios.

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
reference_model
    The G_m family (poles tuned; zeros, unity DC gain, relative degree kept)
    and its -45 deg bandwidth.
relaxed, optimize
    The differentiable casadi trace of the simulator's loop step and the
    multi-start IPOPT on it (the job's optimiser hook).
job
    The resumable job: candidates, finalists, held-out check, report.
__main__
    ``python -m workbench.tune DESIGN.toml --out DIR``.

This package imports nothing heavy on import; ``batch`` (dask) is imported
only when a job actually runs.
"""
