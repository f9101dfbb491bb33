"""workbench.threads: the synthesis and μ entry points run BLAS on one thread and restore it."""

import numpy as np
import pytest

from workbench.threads import single_blas_thread

threadpoolctl = pytest.importorskip("threadpoolctl")


def blas_threads():
    return sorted({p["num_threads"] for p in threadpoolctl.threadpool_info() if p["user_api"] == "blas"})


def test_limits_inside_and_restores_after():
    np.linalg.solve(np.eye(3), np.ones(3))          # numpy's OpenBLAS is loaded
    with threadpoolctl.threadpool_limits(2):
        before = blas_threads()

        @single_blas_thread
        def inside(x):
            """doc kept"""
            return blas_threads(), x

        seen, x = inside(7)
        assert seen == [1] and x == 7 and inside.__doc__ == "doc kept"
        assert blas_threads() == before             # the caller's setting is back


def test_entry_points_are_wrapped():
    from workbench.analysis.mu import mu_bounds
    from workbench.synthesis.riccati import hinfsyn_riccati
    from workbench.synthesis.strategy import hinfsyn_lmi
    for f in (hinfsyn_lmi, hinfsyn_riccati, mu_bounds):
        assert hasattr(f, "__wrapped__"), f.__name__
