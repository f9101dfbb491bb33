"""Solving the synthesis SDPs with cvxpy: solver trouble as a status, and the per-solve record.

Every LMI formulation (:mod:`~workbench.synthesis.lmi_sgc`,
:mod:`~workbench.synthesis.lmi_projected`, :mod:`~workbench.synthesis.lmi_reduced`) runs a
stage 1 (minimize gamma under a compactness bound) and a back-off stage 2 at a fixed gamma
with a coupling margin beta; the ladders of bounds and margins tried are here, with
:func:`stage1_with_bounds` that walks the first one.
"""

from __future__ import annotations

import time
import warnings

from workbench.errors import INFEASIBLE, INFEASIBLE_INACCURATE, SOLUTION_PRESENT, SOLVER_ERROR

__all__ = ["BOUNDS", "BETAS", "solve", "map_status", "record", "stage1_with_bounds"]

#: Stage-1 compactness bounds tried in turn (scaled problem).
BOUNDS = (1e4, 1e3, 1e2)
#: Stage-2 coupling margins beta tried in turn.
BETAS = (1.02, 1.005, 1.001)


def solve(prob, solver, verbose, options):
    """Solve a cvxpy problem; ``(status, error or None, wall time s, iterations or None)``.

    A solver exception becomes the status ``"solver_error"`` with its message.
    """
    # cvxpy is imported here, not at module top: importing it costs about a second, and
    # workbench.synthesis is imported by every later layer whether it solves an SDP or not
    import cvxpy as cp
    t = time.perf_counter()
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            prob.solve(solver=solver, verbose=verbose, **options)
        st = prob.status
        err = None
    except cp.error.SolverError as exc:
        st, err = SOLVER_ERROR, str(exc)
    except Exception as exc:  # noqa: BLE001 - solver trouble is a status
        st, err = SOLVER_ERROR, f"{type(exc).__name__}: {exc}"
    dt = time.perf_counter() - t
    iters = None
    try:
        iters = prob.solver_stats.num_iters if prob.solver_stats is not None else None
    except Exception:  # pragma: no cover
        pass
    return st, err, dt, iters


def map_status(st):
    """A cvxpy status as a status of :mod:`workbench.errors` (optimal, infeasible or solver_error)."""
    if st in SOLUTION_PRESENT:
        return st
    if st in (INFEASIBLE, INFEASIBLE_INACCURATE):
        return INFEASIBLE
    return SOLVER_ERROR


def record(stats, key, t, iters, status):
    """Wall time, iteration count and cvxpy status of one solve, under ``key``."""
    stats["stage_times_s"][key] = t
    stats["iterations"][key] = iters
    stats["cvxpy_status"][key] = status


def stage1_with_bounds(stage1, pl_s, bound, eps, solver, verbose, options, stats):
    """Run ``stage1`` at the compactness bound (default 1e4), then at the
    smaller ones of :data:`BOUNDS` while the solver fails; record each try in
    ``stats``.  Returns ``(s1, cvxpy status, error)``; ``s1[-1]`` tells
    whether the bound was active."""
    bounds = [bound] + [b for b in BOUNDS if b < bound] if bound is not None else list(BOUNDS)
    s1 = st = err = None
    for b in bounds:
        s1, st, err, t, it = stage1(pl_s, b, eps, solver, verbose, options)
        record(stats, f"stage1_bound{b:g}", t, it, st)
        if s1 is not None:
            stats["stage1_bound"] = b
            stats["stage1_bound_active"] = s1[-1]
            break
    return s1, st, err
