"""Tests of workbench.synthesis.dgkf (the Riccati central controller, eps-regularized
for singular plants) and of its use by hinfsyn_lmi."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import control
import scipy.linalg as sla

from workbench.synthesis import dgkf
from workbench.synthesis.partition import partition_plant
from workbench.synthesis.strategy import hinfsyn_lmi
from workbench.lti.norms import hinf_norm, is_stable, lft_lower

from workbench.problems.compleib import COMPLEIB_DIR  # noqa: E402  (the copy in the package)
from tests.independent import check_against_reference  # noqa: E402

COMPLEIB = COMPLEIB_DIR


def _regular_plant(seed):
    """A random regular plant with D11 = 0, D12 = [0; 1], D21 = [0 1] and
    nonzero cross terms D12^T C1, B1 D21^T (no orthogonality assumption)."""
    rng = np.random.default_rng(seed)
    n = 3
    A = rng.normal(size=(n, n))
    B1, B2 = rng.normal(size=(n, 2)), rng.normal(size=(n, 1))
    C1, C2 = rng.normal(size=(2, n)), rng.normal(size=(1, n))
    D12, D21 = np.array([[0.0], [1.0]]), np.array([[0.0, 1.0]])
    P = control.ss(A, np.hstack([B1, B2]), np.vstack([C1, C2]),
                   np.block([[np.zeros((2, 2)), D12], [D21, np.zeros((1, 1))]]))
    return P, (A, B1, B2, C1, C2, D12, D21)


@pytest.mark.parametrize("seed", [3, 4, 5])
def test_gamma_min_and_central_controller_on_regular_plants(seed):
    P, (A, B1, B2, C1, C2, D12, D21) = _regular_plant(seed)
    g = dgkf.gamma_min(A, B1, B2, C1, C2, D12, D21, 1.0, rtol=1e-9)
    assert g is not None
    # the bisection bracket: feasible at g, not just below it
    assert dgkf.solve_ares(A, B1, B2, C1, C2, D12, D21, g) is not None
    assert dgkf.solve_ares(A, B1, B2, C1, C2, D12, D21, g * (1 - 1e-6)) is None
    # the central controller at 1.01 g: stabilizing, closed-loop norm below
    # that level, recomputed independently (Riccati theory: strictly below)
    sol = dgkf.solve_ares(A, B1, B2, C1, C2, D12, D21, 1.01 * g)
    assert sol.ok and sol.status == "ok"
    K = control.ss(*dgkf.central_controller(A, B1, C1, sol))
    CL = lft_lower(P, K, 1, 1)
    assert is_stable(CL)
    gcl = hinf_norm(CL).value
    assert gcl < 1.01 * g
    # ... and no controller beats the optimum: the central one is within
    # the back-off of it from above
    assert gcl >= g * (1 - 1e-6)
    # The LMI optimum of the same plant agrees with the Riccati one to the
    # LMI's solver accuracy (its stage 1 is an interior-point optimum:
    # 2e-3, the tolerance of the known-optimum LMI tests).
    r = hinfsyn_lmi(P, 1, 1)
    assert r.gamma_solver_min == pytest.approx(g, rel=2e-3)


@pytest.mark.parametrize("seed", [3, 4])
def test_gamma_min_matches_slicot(seed):
    """SB10AD's gamma iteration on the same regular plant: both are
    bisections to ~1e-9 of the same Riccati conditions (seen: 5e-10)."""
    pytest.importorskip("slycot")
    P, (A, B1, B2, C1, C2, D12, D21) = _regular_plant(seed)
    g = dgkf.gamma_min(A, B1, B2, C1, C2, D12, D21, 1.0, rtol=1e-10)
    _K, _cl, gam, _rc = control.hinfsyn(P, 1, 1)
    assert g == pytest.approx(float(gam), rel=1e-7)


def _d11_plant(seed):
    """A random 5-state plant with D11 != 0 (3 exogenous channels each way, one control and one
    measurement), as tests/synthesis/test_loop_shift.py draws them."""
    np.random.seed(seed)    # control.rss draws from numpy's global generator
    P = control.rss(5, 4, 4)
    D = 0.5 * np.random.default_rng(seed).standard_normal((4, 4))
    D[3:, 3:] = 0.0
    return control.ss(P.A, P.B, P.C, D)


def test_gamma_test_verdicts_are_monotone_where_scipy_returns_a_non_solution():
    """A controller that reaches γ reaches every γ' > γ, so the verdicts of the γ test are
    monotone in γ. On this plant (seed 8) scipy's ``solve_continuous_are`` returns, at γ in a
    band 3 % below the optimum where the Y-Hamiltonian has eigenvalues on the axis, a positive
    definite, stabilizing matrix that does not solve the equation (relative residual ~0.3): read
    as a solution it made the verdicts alternate and the bracket's feasible end fall 2.8 % below
    the optimum. Now: no infeasible verdict above a feasible one over 61 levels through the
    band, and the bracket contains the γ of an independently verified LMI controller (its
    closed-loop norm recomputed: an upper bound on the optimum) within its 1e-4 width."""
    P = _d11_plant(8)
    pl = partition_plant(P, 1, 1)
    args = (pl.A, pl.B1, pl.B2, pl.C1, pl.C2, pl.D11, pl.D12, pl.D21)
    verdicts = [dgkf.gamma_test(*args, g)[0] for g in np.linspace(0.9, 1.2, 61) * 84.0]
    first = verdicts.index(dgkf.FEASIBLE)
    assert dgkf.INFEASIBLE not in verdicts[first:]
    br = dgkf.riccati_bracket(*args, 1.0)
    lmi = hinfsyn_lmi(P, 1, 1, central=False)
    g_lmi = float(hinf_norm(lft_lower(P, lmi.K, 1, 1)))
    assert lmi.ok and br.ok
    # the lower end is certified (no controller below it); the upper end is a feasible verdict,
    # within the bisection's 1e-4 of the optimum, which the LMI controller reaches to its 1.01
    assert br.lower <= g_lmi and g_lmi <= 1.01 * br.upper and br.upper <= g_lmi * (1 + 1e-3)


def test_are_residual_separates_a_solution_from_a_non_solution():
    """The residual is rounding for scipy's solution of a well-posed ARE (a stable A, so the
    Hamiltonian has no axis eigenvalue) and of order 1 for a perturbed matrix."""
    rng = np.random.default_rng(0)
    a = rng.standard_normal((4, 4)) - 4 * np.eye(4)
    b = rng.standard_normal((4, 2))
    q = np.eye(4)
    r = np.eye(2)
    X = sla.solve_continuous_are(a, b, q, r)
    assert dgkf.are_residual(a, b, q, r, X) < 1e-12
    assert dgkf.are_residual(a, b, q, r, 1.5 * X) > 1e-3
    assert dgkf.are_residual(a, b, q, r, np.full((4, 4), np.nan)) == np.inf


def test_regularize_structure():
    P, (A, B1, B2, C1, C2, D12, D21) = _regular_plant(3)
    D11 = np.zeros((2, 2))
    Ar, B1r, B2r, C1r, C2r, D11r, D12r, D21r = dgkf.regularize(A, B1, B2, C1, C2, D11, D12 * 0, D21 * 0,
                                                                1e-3)
    n = A.shape[0]
    assert B1r.shape == (n, 2 + n + 1) and C1r.shape == (2 + n + 1, n)
    assert D11r.shape == (C1r.shape[0], B1r.shape[1]) and not np.any(D11r)
    # the regularized D12 / D21 have full rank even though the original ones are zero
    assert np.linalg.matrix_rank(D12r) == 1 and np.linalg.matrix_rank(D21r) == 1
    np.testing.assert_array_equal(B1r[:, :2], B1)
    np.testing.assert_array_equal(C1r[:2], C1)


def _reference(name):
    return next(r for r in json.loads((COMPLEIB / "reference.json").read_text()) if r["name"] == name)


def test_regularized_route_reaches_nn3_reference():
    """COMPleib NN3 (D12 = D21 = 0, u and y both at x4): the LMI routes stop
    at 1.06-1.09 x the reference; the eps-regularized Riccati controller is
    within the 1.01 target of #2, verified on the original plant."""
    from workbench.problems.compleib import load_problem
    P, ny, nu = load_problem(COMPLEIB / "NN3.json")
    ref = _reference("NN3")["reference_gamma_upper"]
    res = hinfsyn_lmi(P, ny, nu, formulation="regularized")
    assert res.ok, res.reason
    assert res.method == "riccati_regularized"
    g, _ = check_against_reference(P, res, ny, nu, ref, rel=1e-6)
    # The reduced LMIs put NN3's infimum near 7.90 (test_lmi_reduced):
    # nothing verified can be below it.
    assert g >= 7.85
    assert res.solver_stats.regularization_eps in [r["eps"] for r in res.solver_stats.regularized_scan]


@pytest.mark.slow          # 26-30 s: every LMI realization is tried first
def test_auto_uses_the_regularized_route_on_nn3():
    from workbench.problems.compleib import load_problem
    P, ny, nu = load_problem(COMPLEIB / "NN3.json")
    ref = _reference("NN3")["reference_gamma_upper"]
    res = hinfsyn_lmi(P, ny, nu)
    assert res.ok and res.gamma <= 1.01 * ref
    assert res.method == "riccati_regularized"
    forms = [a.formulation for a in res.solver_stats.attempts]
    assert "regularized" in forms and "reduced" in forms
    # and without it, the LMI result of before (above the target)
    lmi = hinfsyn_lmi(P, ny, nu, regularize=False)
    assert lmi.ok and lmi.method == "lmi" and lmi.gamma > res.gamma


def test_rank_deficient_d12_is_a_status_not_an_exception():
    """D12 = [1 1] (two controls, one direction), D21 = 0, D11 = 0: at small
    eps the regularized D12^T D12 is singular in double precision; the AREs
    report no solution instead of raising, and the route still returns a
    verified controller from the larger eps (bench_properties found the
    crash)."""
    A = np.array([[0.0, 1.0], [0.0, -1.0]])
    B1 = np.array([[0.0], [1.0]])
    B2 = np.array([[0.0, 0.0], [1.0, 0.5]])
    C1 = np.array([[1.0, 0.0], [0.0, 0.0]])
    D12 = np.array([[0.0, 0.0], [1.0, 1.0]])
    C2 = np.array([[1.0, 0.0]])
    D21 = np.zeros((1, 1))
    r = dgkf.regularize(A, B1, B2, C1, C2, np.zeros((2, 1)), D12, D21, 1e-9)
    assert dgkf.solve_ares(*r[:5], r[6], r[7], 10.0) is None
    P = control.ss(A, np.hstack([B1, B2]), np.vstack([C1, C2]),
                   np.block([[np.zeros((2, 1)), D12], [D21, np.zeros((1, 2))]]))
    res = hinfsyn_lmi(P, 1, 2, formulation="regularized")
    assert res.ok, res.reason
    g = hinf_norm(lft_lower(P, res.K, 1, 2)).value
    assert g == pytest.approx(res.gamma, rel=1e-6) and g <= res.gamma_lmi * (1 + 1e-3)
