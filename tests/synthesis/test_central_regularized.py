"""Tests for workbench.synthesis.central_regularized (the central route of singular plants).

Tolerances used below, and why:

* ``gamma <= 1.01 * reference``: the COMPleib target of the synthesis (every route is held to
  it); the reference is COMPleib's ``reference_gamma_upper``.
* ``gamma <= level * (1 + 1e-3)``: the verification rule (VERIFY_NORM_RTOL), re-checked on a
  closed loop recomputed here.
* the contained loop: ``F_l(P_eps, K)``'s (z, w) block against ``F_l(P, K)`` at 1e-12: the same
  matrices up to rounding, since the regularization only appends rows and columns.
* ``gamma(eps)`` non-increasing as eps falls, up to the bisection's relative width (1e-4).
"""

import json

import control
import numpy as np
import pytest

from workbench.lti.norms import hinf_norm, is_stable, lft_lower
from workbench.problems.compleib import COMPLEIB_DIR, load_problem
from workbench.synthesis.bracket import riccati_start_level
from workbench.synthesis.central import trusted_pole_bound
from workbench.synthesis.central_regularized import (CONVERGED_RTOL, REGULARIZED_EPS, regularized_central_result,
                                                     regularized_plant, singular)
from workbench.synthesis.chain import D22Shift, Preconditioning, SynthesisChain
from workbench.synthesis.partition import partition_plant
from workbench.synthesis.strategy import hinfsyn_lmi
from workbench.threads import single_blas_thread
from tests.independent import check_against_reference

# the functions below run on one BLAS thread, as hinfsyn_lmi runs them (a second thread only
# spins on matrices this small: 0.5 s instead of 0.05 s CPU on a loaded machine)
_central_result = single_blas_thread(regularized_central_result)
_bisection = single_blas_thread(riccati_start_level)

REFERENCE = {e["name"]: e for e in json.loads((COMPLEIB_DIR / "reference.json").read_text())}


def _balanced(name):
    P, ny, nu = load_problem(COMPLEIB_DIR / f"{name}.json")
    pl0, d22 = D22Shift.apply(partition_plant(P, ny, nu))
    pl_s, pre = Preconditioning.apply(pl0, "balanced", None)
    return P, ny, nu, pl_s, SynthesisChain(d22, pre)


def test_ac11_answered_by_the_regularized_central_controller():
    # AC11: D21 = 0 (noise-free measurements), so the plain central route has no bisection;
    # before this route the LMIs answered it (2.8089 in ~0.3 s CPU)
    P, ny, nu = load_problem(COMPLEIB_DIR / "AC11.json")
    ref = REFERENCE["AC11"]["reference_gamma_upper"]
    res = hinfsyn_lmi(P, ny, nu)
    assert res.ok and res.method == "riccati_central", res.reason
    assert res.solver_stats.formulation == "central_regularized"
    # no SDP: the only attempt is the regularized central one
    assert [a.formulation for a in res.solver_stats.attempts] == ["central_regularized"]
    g, CL = check_against_reference(P, res, ny, nu, ref, rel=1e-9)
    fastest = float(np.max(np.abs(np.linalg.eigvals(CL.A))))
    assert fastest <= trusted_pole_bound(P.A)
    # the regularized bisections bound the regularized optimum only: not a certified lower bound here
    assert res.gamma_lower_method != "riccati" and res.gamma_lower <= g


def test_regularized_plant_contains_the_original_loop():
    P, ny, nu, pl_s, _chain = _balanced("AC11")
    assert singular(pl_s)
    pr = regularized_plant(pl_s, 1e-2)
    assert not singular(pr)
    rng = np.random.default_rng(0)
    K = control.ss(-np.eye(2) * 3 + 0.1 * rng.standard_normal((2, 2)), rng.standard_normal((2, ny)),
                   rng.standard_normal((nu, 2)), np.zeros((nu, ny)))
    CL = lft_lower(pl_s.ss(), K, ny, nu)
    CLr = lft_lower(pr.ss(), K, ny, nu)
    nz, nw = pl_s.C1.shape[0], pl_s.B1.shape[1]
    for M, Mr in ((CL.A, CLr.A), (CL.B, CLr.B[:, :nw]), (CL.C, CLr.C[:nz]), (CL.D, CLr.D[:nz, :nw])):
        np.testing.assert_allclose(Mr, M, atol=1e-12)


def test_gamma_of_eps_is_non_increasing_as_eps_falls():
    *_, pl_s, _chain = _balanced("AC11")
    ups = [_bisection(regularized_plant(pl_s, e)).upper for e in REGULARIZED_EPS]
    assert all(b <= a * (1 + 1e-4) for a, b in zip(ups, ups[1:]))


@pytest.mark.parametrize("name", ["PAS", "FS"])
def test_no_controller_where_gamma_of_eps_does_not_settle(name):
    # PAS: the infimum is near 0 and gamma(eps) falls tenfold per decade of eps; FS: its
    # bisections stop wide (unknown verdicts), so their feasible ends say nothing about settling
    # (counted as settled, FS's controller was 2.3 % above the reference)
    P, ny, nu, pl_s, chain = _balanced(name)
    res, scan = _central_result(P, ny, nu, pl_s, chain, pole_bound=trusted_pole_bound(P.A), first_backoff=1.001,
                                t0=0.0)
    assert res is None
    assert len(scan) == len(REGULARIZED_EPS)
    assert not any("central_levels" in row for row in scan)
    for a, b in zip(scan, scan[1:]):
        settled = (a["gamma_upper"] is not None and b["gamma_upper"] is not None
                   and b["gamma_upper"] >= a["gamma_upper"] * (1 - CONVERGED_RTOL)
                   and a["gamma_upper"] - a["gamma_lower"] <= CONVERGED_RTOL * a["gamma_upper"]
                   and b["gamma_upper"] - b["gamma_lower"] <= CONVERGED_RTOL * b["gamma_upper"])
        assert not settled
