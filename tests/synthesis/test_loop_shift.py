"""The central controller of plants with D11 != 0 by loop shifting (synthesis/loop_shift.py).

References independent of the code under test: the Möbius identity the transformed plant must
satisfy frequency by frequency (solved here from its definition), the certified bracket of the
general γ test (Glover–Doyle conditions, a different computation: no loop shift), the closed-loop
H∞ norm recomputed by the Hamiltonian test, the LMI route on the same plant, and COMPleib's
reference values for its two D11 != 0 problems that meet the Riccati assumptions (AC4, NN13),
and on Skogestad & Postlethwaite's p. 325 problem the exact rational value of the closed loop
at ω = 0 and the inequality μ ≤ ‖N‖∞.
"""

import json
from pathlib import Path

import control
import numpy as np
import pytest
from scipy.optimize import minimize_scalar

from workbench.analysis.mu import mu_bounds
from workbench.design.model import load
from workbench.lti.freq import frequency_response
from workbench.lti.norms import hinf_norm, is_stable, lft_lower
from workbench.problem import problem
from workbench.problems.compleib import COMPLEIB_DIR, load_problem
from workbench.synthesis import central, dgkf, loop_shift
from workbench.synthesis.central import AGREEMENT_RTOL
from workbench.synthesis.loop_shift import central_controller_d11, d11_removed, parrott_feedthrough, state_scaling
from workbench.synthesis.partition import partition_plant
from workbench.synthesis.strategy import hinfsyn_lmi
from tests.exact import exact_dc


def _random_plant(seed, n=5, nw=3, nz=3):
    """A stable plant with a generic D11, drawn from ``seed`` alone (control.rss draws from
    numpy's global state, which made the draw depend on the tests run before)."""
    rng = np.random.default_rng(seed)
    Q, _ = np.linalg.qr(rng.standard_normal((n, n)))
    S = rng.standard_normal((n, n))
    # symmetric part negative definite (poles in -5..-0.2 before the skew part): stable
    A = Q @ np.diag(-rng.uniform(0.2, 5.0, n)) @ Q.T + 0.5 * (S - S.T)
    B, C = rng.standard_normal((n, nw + 1)), rng.standard_normal((nz + 1, n))
    D = 0.5 * rng.standard_normal((nz + 1, nw + 1))
    D[nz:, nw:] = 0.0
    return control.ss(A, B, C, D)


def test_parrott_feedthrough_is_a_contraction_above_the_d11_bound():
    """The least σ̄(D11 + D12 D_K D21) over scalar D_K (brute force: a bounded scalar
    minimization) is the D11 bound; above it (1.001, 2, 10 ×) the central completion's σ̄ is
    below the level, and below it (0.999 ×) no loop shift is made (d11_removed refuses)."""
    rng = np.random.default_rng(4)
    for _ in range(5):
        D11, D12, D21 = rng.standard_normal((3, 3)), rng.standard_normal((3, 1)), rng.standard_normal((1, 3))
        best = minimize_scalar(lambda k: np.linalg.norm(D11 + D12 * k @ D21, 2), bounds=(-50, 50),
                               method="bounded", options={"xatol": 1e-10}).fun
        for f in (1.001, 2.0, 10.0):
            DK, smax = parrott_feedthrough(D11, D12, D21, f * best)
            assert DK is not None and best * (1 - 1e-6) <= smax < f * best
        pl = partition_plant(control.ss(-np.eye(1), np.ones((1, 4)), np.ones((4, 1)),
                                        np.block([[D11, D12], [D21, np.zeros((1, 1))]])), 1, 1)
        assert d11_removed(pl, 0.999 * best) is None


def test_transformed_plant_is_the_moebius_map_of_the_loop():
    """For any controller K0 of the transformed plant, F_l(P~, K0) = S(Θ, F_l(P, K)/γ) with
    K = ls.controller(K0): the star product of the unitary Θ and the γ-normalized loop,
    evaluated from its definition −D + (I−DD^T)^{1/2} T (I − D^T T)^{-1} (I−D^T D)^{1/2}
    (1e-9 relative: two realizations of one transfer matrix, rounding ~1e-13)."""
    P = _random_plant(1)
    pl = partition_plant(P, 1, 1)
    g = 3.0 * parrott_feedthrough(pl.D11, pl.D12, pl.D21, 1e6)[1] + 1.0
    ls = d11_removed(pl, g)
    assert ls is not None and np.all(ls.plant.D11 == 0)
    rng = np.random.default_rng(2)
    K0 = control.ss(-np.eye(2) + 0.1 * rng.standard_normal((2, 2)), rng.standard_normal((2, 1)),
                    rng.standard_normal((1, 2)), 0.3 * rng.standard_normal((1, 1)))
    K = control.ss(*ls.controller(*(np.asarray(x, float) for x in (K0.A, K0.B, K0.C, K0.D))))
    D = (pl.D11 + pl.D12 @ ls.DK @ pl.D21) / g
    nz, nw = D.shape

    def sqrtm(M):
        w, V = np.linalg.eigh(M)
        return (V * np.sqrt(w)) @ V.T

    Sz, Sw = sqrtm(np.eye(nz) - D @ D.T), sqrtm(np.eye(nw) - D.T @ D)
    for w in (0.03, 0.4, 2.0, 15.0):
        T = frequency_response(lft_lower(P, K, 1, 1), [w])[0] / g
        ref = -D + Sz @ T @ np.linalg.solve(np.eye(nw) - D.T @ T, Sw)
        got = frequency_response(lft_lower(ls.plant.ss(), K0, 1, 1), [w])[0]
        assert np.abs(got - ref).max() <= 1e-9 * max(1.0, np.abs(ref).max())


@pytest.mark.parametrize("seed", range(6))
def test_central_controller_d11_meets_its_level(seed):
    """On random plants with D11 != 0: the central controller at 1.001 × the general γ test's
    feasible end stabilizes the plant as given, its recomputed closed-loop norm is below the
    level and not below the bracket's certified lower end (1e-7: the Hamiltonian norm's rtol)."""
    P = _random_plant(seed)
    pl = partition_plant(P, 1, 1)
    assert np.any(pl.D11 != 0)
    br = dgkf.riccati_bracket(pl.A, pl.B1, pl.B2, pl.C1, pl.C2, pl.D11, pl.D12, pl.D21, 1.0)
    assert br.ok
    level = 1.001 * br.upper
    parts, _, _ = central_controller_d11(pl, level)
    cl = lft_lower(P, control.ss(*parts), 1, 1)
    assert is_stable(cl)
    g = float(hinf_norm(cl))
    assert br.lower * (1 - 1e-7) <= g < level


@pytest.mark.parametrize("seed", range(3))
def test_default_route_on_d11_plants_matches_the_lmis(seed):
    """hinfsyn_lmi by default (loop_shift=True) answers D11 != 0 plants with the loop-shifted
    central controller; its verified γ is within the LMI route's 1.01 back-off of the LMI
    route's γ (both recomputed on P) and above the certified lower bound."""
    P = _random_plant(10 + seed)
    r = hinfsyn_lmi(P, 1, 1)
    lmi = hinfsyn_lmi(P, 1, 1, central=False)
    assert r.ok and lmi.ok and r.method == "riccati_central"
    assert r.gamma <= 1.01 * lmi.gamma
    assert r.gamma >= r.gamma_lower * (1 - 1e-7)


@pytest.mark.parametrize("name", ["AC4", "NN13"])
def test_compleib_d11_problems_within_reference(name):
    """COMPleib's D11 != 0 problems that meet the Riccati assumptions: the default route is
    the loop-shifted central controller, verified, within 1.01 × the reference γ (the
    acceptance of bench_hinf.py); loop_shift=False gives them to the LMIs."""
    ref = {e["name"]: e for e in json.load(open(COMPLEIB_DIR / "reference.json"))}[name]
    P, ny, nu = load_problem(COMPLEIB_DIR / f"{name}.json")
    r = hinfsyn_lmi(P, ny, nu)
    assert r.ok and r.method == "riccati_central"
    assert hinfsyn_lmi(P, ny, nu, loop_shift=False).method == "lmi"
    assert float(hinf_norm(lft_lower(P, r.K, ny, nu))) <= 1.01 * ref["reference_gamma_upper"]


def test_state_scaling_is_exact_and_balances_each_state():
    """States whose input rows and output columns differ by up to 1e15: after the scaling the
    ratio ‖C_:i‖ / ‖B_i:‖ is within [1/2, 2] for each, d is a power of two, and the similarity
    is exact (D^{-1} A' D reproduces A bit for bit; a zero row keeps d = 1)."""
    rng = np.random.default_rng(3)
    A, B, C = rng.standard_normal((5, 5)), rng.standard_normal((5, 2)), rng.standard_normal((2, 5))
    s = np.array([1e7, 1e-8, 3.0, 1.0, 1.0])
    A, B, C = A * s[:, None] / s[None, :], B * s[:, None], C / s[None, :]
    B[4] = 0.0
    A2, B2, C2, d = state_scaling(A, B, C)
    ratio = np.linalg.norm(C2, axis=0)[:4] / np.linalg.norm(B2, axis=1)[:4]
    assert np.all((ratio >= 0.5) & (ratio <= 2.0))
    assert np.array_equal(np.exp2(np.round(np.log2(d))), d) and d[4] == 1.0
    assert np.array_equal(A2 / d[:, None] * d[None, :], A)
    assert np.array_equal(B2 / d[:, None], B) and np.array_equal(C2 * d[None, :], C)


def _p325():
    pr = problem(load(Path(__file__).resolve().parents[2] / "designs" / "skogestad_p325.toml"))
    return pr, pr.synthesis_plant


def test_skogestad_p325_loop_shift_controller_evaluates_as_the_exact_loop():
    """Skogestad & Postlethwaite's p. 325 (D11 = diag(0.5, 0.5), the weight's pole at −1e-6):
    the default route is the loop-shifted central controller; its closed loop evaluated the
    way μ evaluates it (Hessenberg form) at ω = 0 matches the exact rational value of the same
    float realization to 1e-6 relative (the unscaled controller's loop read 14.2 against 1.18),
    and the robust-performance μ peak is at most the loop's H∞ norm (μ ≤ σ̄ ≤ ‖N‖∞ exactly;
    1e-3 for the D-scale optimizer's tolerance), where the unscaled one read 4.88."""
    pr, P = _p325()
    r = hinfsyn_lmi(P, pr.nmeas, pr.ncon)
    assert r.ok and r.method == "riccati_central", r.reason
    N = lft_lower(pr.P, r.K, pr.nmeas, pr.ncon)
    A, B, C, D = (np.asarray(x, float) for x in (N.A, N.B, N.C, N.D))
    exact = exact_dc(A, B, C, D)
    got = frequency_response(N, [0.0])[0]
    assert np.linalg.norm(got - exact, 2) <= 1e-6 * np.linalg.norm(exact, 2)
    mu = mu_bounds(N, list(pr.robust_performance_blocks))
    assert mu.peak_upper <= r.gamma * (1 + 1e-3)


def test_unscaled_p325_controller_is_refused_by_the_evaluation_gate_until_loop_balanced(monkeypatch):
    """Without the state scaling the p. 325 loop-shifted controller verifies, but its loop's
    Hessenberg evaluation at ω = 0 differs from the refined solve by more than 1 (the 14.2
    against 1.18): the gate refuses it as built. The same controller loop-balanced (a diagonal
    similarity of powers of two) agrees within AGREEMENT_RTOL and is accepted at the first level,
    and its robust-performance μ peak is at most its H∞ norm (μ ≤ σ̄ ≤ ‖N‖∞; 1e-3 for the
    D-scale optimizer)."""
    monkeypatch.setattr(loop_shift, "state_scaling", lambda A, B, C: (A, B, C, np.ones(A.shape[0])))
    pr, P = _p325()
    r = hinfsyn_lmi(P, pr.nmeas, pr.ncon)
    assert r.ok and r.method == "riccati_central", r.reason
    first = r.solver_stats.attempts[0]
    assert first.formulation == "central" and first.realization == "balanced" and first.verified
    level = first.central_levels[0]
    assert level["evaluation_agreement"] > 1.0
    assert level["accepted"] and level["loop_balanced"]
    assert level["evaluation_agreement_loop_balanced"] <= AGREEMENT_RTOL
    CL = lft_lower(P, r.K, pr.nmeas, pr.ncon)
    assert central.evaluation_agreement(P, CL, np.linalg.eigvals(CL.A))[0] <= AGREEMENT_RTOL
    mu = mu_bounds(lft_lower(pr.P, r.K, pr.nmeas, pr.ncon), list(pr.robust_performance_blocks))
    assert mu.peak_upper <= r.gamma * (1 + 1e-3)
