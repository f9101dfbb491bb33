"""Tests of workbench.analysis.dk: μ-synthesis by D-K iteration (D-scale fits: tests/analysis/test_dscale.py).

Tolerances: μ bounds are certified (lower ≤ μ ≤ upper), so "upper ≥ lower" is
asserted up to 1e-9 rounding; with ≤ 3 full blocks the D-scaled bound is
exact and the gap is asserted < 1e-3 (the accuracy target).  The
D-K μ of the returned K is the best iteration's, re-analysed on an adaptive
grid that contains the DK grid, so it may exceed the fixed-grid value only
by what refinement finds between grid points: 1e-3 relative.
"""

from __future__ import annotations

import numpy as np
import pytest
import control

from workbench.errors import SystemShapeError
import workbench.analysis
from workbench.analysis.blocks import as_block_structure, indicator_matrices
from workbench.analysis.dk import dk_iteration
from workbench.analysis.mu import mu_bounds
from workbench.lti.freq import frequency_response
from workbench.problems.two_mass_static import stiffness_loop_matrix, two_mass_plant
from workbench.lti.norms import is_stable, lft_lower


def test_dk_names_are_exported_by_the_package():
    assert workbench.analysis.dk_iteration is dk_iteration
    assert workbench.analysis.fit_dscale is workbench.analysis.dscale.fit_dscale


# ---------------------------------------------------------------------------
# D-K iteration on a small robust-performance problem
# ---------------------------------------------------------------------------
def _small_rp_plant():
    """SISO plant with input multiplicative uncertainty W_i and sensitivity weight W_p.

    Inputs [w_Δ, d, u], outputs [z_Δ, e, y]:  z = W_i u, e = W_p (G (u + w) + d), y = −(G (u + w) + d).
    """
    # states [x_G, x_Wi, x_Wp]; G = 2/(s+1), W_i = 2 (s+0.4)/(s+4), W_p = 0.5 + 0.975/(s+0.05)
    A = [[-1.0, 0, 0], [0, -4.0, 0], [1.0, 0, -0.05]]
    B = [[2.0, 0, 2.0], [0, 0, 1.0], [0, 1.0, 0]]
    C = [[0, -7.2, 0], [0.5, 0, 0.975], [-1.0, 0, 0]]
    D = [[0, 0, 2.0], [0, 0.5, 0], [0, -1.0, 0]]
    return control.ss(A, B, C, D)


@pytest.fixture(scope="module")
def small_dk():
    P = _small_rp_plant()
    om = np.logspace(-3, 3, 60)
    res = dk_iteration(P, 1, 1, [(1, 1), (1, 1)], omega=om, max_iter=4)   # hinfsyn_lmi K steps
    return P, om, res


def test_dk_small_every_iteration_verified(small_dk):
    P, om, res = small_dk
    assert res.ok and res.status in ("converged", "max_iter"), res.reason
    assert len(res.iterations) >= 2            # at least one D step was taken
    for it in res.iterations:
        assert it.closed_loop_stable and it.verified
        assert it.mu_peak >= it.mu_peak_lower * (1 - 1e-9)
        assert it.mu_peak_lower > 0
        assert it.controller_order >= 1 and it.gamma > 0
        # independent re-check: the recorded K stabilises the unscaled loop and has that μ
        N = lft_lower(P, it.K, 1, 1)
        assert is_stable(N)
        r = mu_bounds(N, [(1, 1), (1, 1)], om, adaptive=False)
        assert np.isclose(r.peak_upper, it.mu_peak, rtol=1e-6)
        assert r.peak_gap < 1e-3           # two full blocks: the bound is exact
    first = res.iterations[0]
    assert first.fit_orders == (0, 0) and first.k_step == "hinfsyn_lmi"
    # D = 1 in the first step: μ ≤ σ̄ ≤ ‖N‖∞ = γ
    assert first.mu_peak <= first.gamma * (1 + 1e-6)


def test_dk_small_returns_the_best_iteration(small_dk):
    P, om, res = small_dk
    mus = [it.mu_peak for it in res.iterations]
    first = res.iterations[0]
    assert res.best_iteration == int(np.argmin(mus))
    assert res.K is res.iterations[res.best_iteration].K
    assert min(mus) <= first.mu_peak
    # the final (adaptive) analysis of the best K: never far above its grid value, bracketed
    assert res.mu_peak <= min(mus) * (1 + 1e-3)
    assert res.mu_peak >= res.mu_peak_lower * (1 - 1e-9)
    assert res.mu_peak <= first.mu_peak * (1 + 1e-3)
    # this problem does gain from D-scaling: more than 1 % below the plain H∞ design
    assert res.mu_peak < 0.99 * first.mu_peak


def test_dk_small_fits_stable_min_phase_and_within_tolerance(small_dk):
    """Each D step's fits: stable, minimum phase, and σ̄(D_fit N D_fit⁻¹) within the
    reported fit error of the per-frequency μ̄ — recomputed here from the realized
    d(s) (state space), not from the fit's own magnitude formula."""
    P, om, res = small_dk
    bs = as_block_structure([(1, 1), (1, 1)])
    Prow, Pcol = indicator_matrices(bs)
    for prev, it in zip(res.iterations[:-1], res.iterations[1:]):
        fits = it.fits
        assert fits[-1] is None                   # the last block is normalised to d = 1
        for f in fits[:-1]:
            assert np.all(f.poles < 0) and np.all(f.zeros < 0)
            assert is_stable(f.tf) and is_stable(f.inverse)
        N = lft_lower(P, prev.K, 1, 1)
        r = mu_bounds(N, bs, om, adaptive=False)
        Ms = frequency_response(N, om)
        mags = np.ones((om.size, 2))
        mags[:, 0] = np.abs(frequency_response(fits[0].tf, om)[:, 0, 0])
        A = (mags @ Prow.T)[:, :, None] * Ms / (mags @ Pcol.T)[:, None, :]
        s = np.linalg.norm(A, 2, axis=(1, 2))
        assert np.all(s >= r.upper * (1 - 1e-6))  # μ̄ is the minimum over D
        err = np.max((r.upper / r.peak_upper) * (s - r.upper) / r.peak_upper)
        assert err <= it.fit_error + 1e-6
        assert np.isclose(s.max(), it.fit_peak, rtol=1e-6)
        # automatic order: within fit_tol (0.01), or the largest order was needed
        assert it.fit_error <= 0.01 or it.fit_orders[0] == 4
        # the previous K is feasible for the scaled K step: its γ bounds the grid peak
        assert it.fit_peak <= it.gamma_bound * (1 + 1e-6)


# ---------------------------------------------------------------------------
# failures are statuses
# ---------------------------------------------------------------------------
class _Failed:
    K = None
    gamma = np.nan
    ok = False
    status = "solver_error"
    reason = "deliberate"


def _fail(*_a, **_k):
    return _Failed()


def _never(*_a, **_k):
    raise AssertionError("synthesis must not be reached for a bad structure")


def test_dk_first_k_step_failure_is_a_status():
    res = dk_iteration(_small_rp_plant(), 1, 1, [(1, 1), (1, 1)], omega=np.logspace(-2, 2, 20),
                       synthesize=_fail, fallback=None)
    assert res.K is None and not res.ok
    assert res.status == "synthesis_failed" and "solver_error" in res.reason
    assert len(res.iterations) == 1 and res.iterations[0].controller_order == -1


def test_dk_fallback_k_step_is_recorded():
    from workbench.synthesis.strategy import hinfsyn_lmi
    res = dk_iteration(_small_rp_plant(), 1, 1, [(1, 1), (1, 1)], omega=np.logspace(-2, 2, 20),
                       synthesize=_fail, fallback=hinfsyn_lmi, max_iter=1, final_adaptive=False)
    assert res.ok
    assert res.iterations[0].k_step.startswith("hinfsyn_lmi (fallback: _fail gave solver_error")


def test_dk_iteration_rejects_bad_input():
    P = _small_rp_plant()
    with pytest.raises(SystemShapeError, match="need 2x2"):
        dk_iteration(P, 1, 1, [(1, 1)], synthesize=_never)
    with pytest.raises(SystemShapeError, match="real scalar blocks of size 1"):
        dk_iteration(P, 1, 1, [(-2, 0)], synthesize=_never)
    with pytest.raises(SystemShapeError, match="max_iter"):
        dk_iteration(P, 1, 1, [(1, 1), (1, 1)], max_iter=0, synthesize=_never)
    with pytest.raises(SystemShapeError, match="fallback"):
        dk_iteration(P, 1, 1, [(1, 1), (1, 1)], fallback="slycot", synthesize=_never)


def test_dk_report_turns_an_error_into_a_status():
    """`synthesize --dk` must not crash on a D-K failure: the report entry carries it."""
    from workbench.analysis.report import dk_report
    from workbench.design.model import load
    from workbench.plant import generalized_plant
    design = load("designs/zhang2005.toml")
    rep = dk_report(design, generalized_plant(design), max_iter=0)
    out = rep.to_dict()
    assert out["status"] == "error" and "max_iter" in out["reason"]
    assert out["mu_upper_peak"] is None and rep.mu is None and not rep.ok


# ---------------------------------------------------------------------------
# Skogestad & Postlethwaite p. 325 (dkpy's example), slow
# ---------------------------------------------------------------------------
@pytest.mark.slow
def test_dk_iteration_skogestad_lmi():
    """D-K with LMI K steps on S&P p.325 reaches μ ≤ 1.01, every K step LMI.

    S&P (2006, §8.12.4) report μ = 1.02 after three iterations. Measured here (1 BLAS
    thread): 1.1885, 1.0385, 1.0308, 1.0238, 1.0192, 1.0151, 1.0118, 1.0093 over eight K
    steps (~50 s CPU; dkpy 0.1.9's eight take 86 s, benchmarks/results/dk.md). The
    trajectory falls by 0.2-0.4 % per K step and its digits move with the D fits and the LMI
    solves on another platform, so the test allows ten K steps: the bound 1.01 is the target,
    not loosened. A D-K that stalls (above 1.045 after the first D step, or not improving by
    at least 0.1 % per step until it is below 1.01), or whose K steps drop into the SB10AD
    fallback, fails. Each K is checked here on the unscaled loop: closed-loop poles from the
    state-space data with numpy, and μ recomputed on that closed loop.
    """
    from workbench.problems.examples import skogestad_p325
    P, _ = skogestad_p325()
    blocks = [(1, 1), (1, 1), (2, 2)]
    om = np.logspace(-3, 3, 61)
    res = dk_iteration(P, 2, 2, blocks, omega=om, max_iter=10)
    assert res.ok, res.reason
    assert res.iterations[0].mu_peak > 1.15
    assert res.iterations[1].mu_peak < 1.045
    for it in res.iterations:
        assert it.k_step == "hinfsyn_lmi", it.k_step
        assert it.verified and it.mu_peak >= it.mu_peak_lower * (1 - 1e-9)
        poles, _ = _independent_closed_loop_check(P, it.K, 2, 2)
        assert np.max(poles.real) < 0
        r = mu_bounds(lft_lower(P, it.K, 2, 2), blocks, om, adaptive=False)
        assert np.isclose(r.peak_upper, it.mu_peak, rtol=1e-6)
    assert res.mu_peak <= 1.01
    assert res.mu_peak >= res.mu_peak_lower * (1 - 1e-9)


# ---------------------------------------------------------------------------
# LMI K steps on D-scaled plants
# ---------------------------------------------------------------------------
def _independent_closed_loop_check(P, K, nmeas, ncon):
    """Closed-loop poles and a frequency-grid lower bound on the H∞ norm, computed here from
    the state-space data with numpy only (not through workbench.lti.norms or the synthesis)."""
    A, B, C, D = (np.asarray(M, float) for M in (P.A, P.B, P.C, P.D))
    Ak, Bk, Ck, Dk = (np.asarray(M, float) for M in (K.A, K.B, K.C, K.D))
    nw, nz = B.shape[1] - ncon, C.shape[0] - nmeas
    B1, B2, C1, C2 = B[:, :nw], B[:, nw:], C[:nz], C[nz:]
    D11, D12, D21, D22 = D[:nz, :nw], D[:nz, nw:], D[nz:, :nw], D[nz:, nw:]
    assert np.all(D22 == 0)
    Acl = np.block([[A + B2 @ Dk @ C2, B2 @ Ck], [Bk @ C2, Ak]])
    Bcl = np.vstack([B1 + B2 @ Dk @ D21, Bk @ D21])
    Ccl = np.hstack([C1 + D12 @ Dk @ C2, D12 @ Ck])
    Dcl = D11 + D12 @ Dk @ D21
    poles = np.linalg.eigvals(Acl)
    w = np.concatenate([[0.0], np.logspace(-6, 6, 1500)])
    peak = max(np.linalg.norm(Ccl @ np.linalg.solve(1j * wk * np.eye(Acl.shape[0]) - Acl, Bcl) + Dcl, 2) for wk in w)
    return poles, float(peak)


@pytest.mark.slow
def test_dk_scaled_paper_plant_solves_by_lmi():
    """benchmarks/cases/dk_scaled_paper_plant.npz (the paper plant scaled by the D of D-K
    iteration 1; 24 states, poles 1e-5..9e4 rad/s) solves by the LMI route: a verified
    controller whose closed loop, recomputed here, is stable with a norm within the LMI's
    certificate (the verification tolerance 1e-3) and within the back-off (1 %) and the LMI's
    solver gap (2e-3, as in tests/synthesis/test_strategy.py) of the Riccati optimum, which SLICOT
    SB10AD computes here independently (0.98411); the certified lower bound is below it.
    Before the Riccati-started stage 2 and the sectioned balancing this returned
    verification_failed (unstable closed loop) and D-K fell back to SB10AD."""
    from pathlib import Path
    from workbench.synthesis.strategy import hinfsyn_lmi, hinfsyn_riccati
    z = np.load(Path(__file__).resolve().parents[2] / "benchmarks" / "cases" / "dk_scaled_paper_plant.npz")
    Ps = control.ss(z["A"], z["B"], z["C"], z["D"])
    # the LMI route (central=False): the default would answer this regular D11 = 0 plant by the
    # central route, which tests/synthesis/test_central.py covers
    r = hinfsyn_lmi(Ps, 2, 1, backoff=1.01, central=False)
    assert r.ok and r.method == "lmi", r.reason
    poles, peak = _independent_closed_loop_check(Ps, r.K, 2, 1)
    assert np.max(poles.real) < 0
    # the grid peak is a lower bound on the norm: below the certificate and within 1e-3 of gamma
    assert peak <= r.gamma_lmi * (1 + 1e-3)
    assert peak <= r.gamma * (1 + 1e-9) and peak >= r.gamma * (1 - 1e-3)
    ric = hinfsyn_riccati(Ps, 2, 1)
    if ric.status == "unavailable":
        pytest.skip(ric.reason)
    assert ric.ok, ric.reason
    assert r.gamma <= 1.01 * (1 + 2e-3) * ric.gamma
    assert r.gamma_lower <= ric.gamma * (1 + 1e-6) and r.gamma_lower <= r.gamma


@pytest.mark.slow
def test_dk_paper_uses_lmi_k_steps_in_every_iteration():
    """D-K on the paper design: every K step is the LMI route (no SB10AD fallback), verified on
    the unscaled loop, and μ does not get worse than the H∞ design's."""
    from workbench.design.model import load
    from workbench.plant import generalized_plant
    d = load("designs/zhang2005.toml")
    P = generalized_plant(d)
    res = dk_iteration(P, 2, 1, list(d.uncertainty_structure), max_iter=3,
                       synth_options={"backoff": d.synthesis.backoff})
    assert res.ok, res.reason
    assert len(res.iterations) >= 2
    for it in res.iterations:
        assert it.k_step.startswith("hinfsyn_lmi"), it.k_step
        assert it.verified and it.closed_loop_stable
        N = lft_lower(P, it.K, 2, 1)
        assert is_stable(N)
    assert res.mu_peak <= res.iterations[0].mu_peak * (1 + 1e-3)


@pytest.mark.slow
def test_dk_with_a_real_block_two_mass():
    """A real stiffness block: the controller is stable over the whole parameter range
    (eigenvalues swept densely over δ ∈ [−1, 1]) and its mixed μ is not above that of the
    complex-cover D-K controller (the same K steps; chosen by mixed μ)."""
    P = two_mass_plant()
    mixed = dk_iteration(P, 1, 1, [(-1, 0), (2, 2)], max_iter=3, final_adaptive=False)
    cover = dk_iteration(P, 1, 1, [(1, 1), (2, 2)], max_iter=3, final_adaptive=False)
    assert mixed.ok and cover.ok
    for res in (mixed,):
        N = lft_lower(P, res.K, 1, 1)
        worst = max(np.linalg.eigvals(stiffness_loop_matrix(N, d)).real.max() for d in np.linspace(-1, 1, 2001))
        assert worst < 0
    Nc = lft_lower(P, cover.K, 1, 1)
    mu_cover_K = mu_bounds(Nc, [(-1, 0), (2, 2)], mixed.mu.omega, adaptive=False).peak_upper
    # 1e-6: the two evaluate the same loops on the same grid; only the LMI's bisection differs
    assert mixed.mu_peak <= mu_cover_K * (1 + 1e-6)


def test_options_object_and_keywords_are_the_same_knobs(paper_plant):
    from workbench.analysis.dk import DKOptions
    blocks = [(1, 1), (4, 2)]
    # max_iter is validated before any work: both spellings reach the same check
    for kw in ({"max_iter": 0}, {"options": DKOptions(max_iter=0)}):
        with pytest.raises((ValueError, SystemShapeError), match="max_iter"):
            dk_iteration(paper_plant, 2, 1, blocks, **kw)
    with pytest.raises(TypeError, match="max_iters"):
        dk_iteration(paper_plant, 2, 1, blocks, max_iters=3)      # a misspelt knob names itself


def test_k_step_options_keep_the_lmis_on_d_scaled_plants():
    """The default K step asks hinfsyn_lmi for the LMI route on the D-scaled (D11 != 0) plants
    (loop_shift=False) and leaves the evaluation gate to the unscaled loop (evaluation_gate=False)
    unless the caller chose; another synthesizer's options are its own."""
    from workbench.analysis.dk import k_step_options
    from workbench.synthesis.strategy import hinfsyn_lmi, hinfsyn_riccati

    assert k_step_options(hinfsyn_lmi, None) == {"loop_shift": False, "evaluation_gate": False}
    assert k_step_options(hinfsyn_lmi, {"loop_shift": True, "backoff": 1.02, "evaluation_gate": True}) == {
        "loop_shift": True, "backoff": 1.02, "evaluation_gate": True}
    assert k_step_options(hinfsyn_riccati, {"x": 1}) == {"x": 1}
