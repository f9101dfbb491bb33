"""D,G-K iteration (analysis/dgk.py) and the worst-case gain (analysis/worst_case_gain.py).

Fast tests check the pieces against exact references (the D,G multiplier the J-spectral factor
must reproduce, the disc loop solved as a linear system, a scalar LFT whose worst case is known
in closed form). The slow tests run the synthesis on the Barros–Fekri–Athans problem (MATLAB's
mixed-μ example) against its published verdicts, and on the two-mass spring; every controller
is judged independently of the iteration: mixed μ on the unscaled loop, closed-loop eigenvalues
with the plant rebuilt from the design file at 201 stiffness values, the exact real margin, and
the worst-case gain attained by explicit perturbations.
"""

from pathlib import Path

import control
import numpy as np
import pytest

from workbench.analysis.blocks import as_block_structure
from workbench.analysis.dgk import (complex_cover, dgk_iteration, g_values, j_factor, shift_response,
                                    shifted_plant, start_fits)
from workbench.analysis.dk import DKIteration, DKResult, dk_iteration
from workbench.analysis.dscale import fit_dscale
from workbench.analysis.real_margin import real_stability_margin
from workbench.analysis.worst_case_gain import worst_case_gain
from workbench.design.model import load
from workbench.errors import SystemShapeError
from workbench.lti.freq import frequency_response
from workbench.lti.norms import lft_lower
from workbench.problem import problem

ROOT = Path(__file__).resolve().parents[2]


def test_j_factor_reproduces_the_dg_multiplier():
    """Θ^H J Θ = [[1, −jc], [jc, −1]] on the axis, c = 2 Im ŷ(jω): the D,G multiplier of a real
    scalar, recomputed from its definition (1e-9: a Riccati solution of a 2×8-state problem
    whose entries are O(10); rounding is ~1e-14)."""
    rng = np.random.default_rng(3)
    poles = np.array([0.1, 0.3, 1.0, 3.0, 10.0])
    alpha = rng.uniform(-5, 5, poles.size)
    A, B, F = j_factor(alpha, poles)
    assert np.linalg.eigvals(A).real.max() < 0 and np.linalg.eigvals(A - B @ F).real.max() < 0
    J = np.diag([1.0, -1.0])
    for w in np.logspace(-3, 3, 25):
        T = np.eye(2) + F @ np.linalg.solve(1j * w * np.eye(A.shape[0]) - A, B)
        c = g_values(alpha, poles, [w])[0]
        Pi = np.array([[1.0, -1j * c], [1j * c, -1.0]])
        assert np.abs(T.conj().T @ J @ T - Pi).max() <= 1e-9 * (1 + abs(c))


def test_shift_response_is_the_disc_loop():
    """The rank-one update equals the loop w_0 = (h/β) z_0 + w', z_0' = r z_0 solved as a linear
    system (1e-12 relative: one 3×3 solve per frequency)."""
    rng = np.random.default_rng(0)
    Ms = rng.standard_normal((6, 3, 3)) + 1j * rng.standard_normal((6, 3, 3))
    c = rng.uniform(-3, 3, 6)
    h, r, beta = 1j * c, np.sqrt(1 + c * c), 1.3
    got = shift_response(Ms, 0, h, r, beta)
    for i in range(6):
        E = np.zeros((3, 3), complex)
        E[0, 0] = h[i] / beta
        # z = N (w' + E z)  =>  z = (I − N E)^{-1} N w'
        ref = np.linalg.solve(np.eye(3) - Ms[i] @ E, Ms[i])
        ref[0, :] *= r[i]
        assert np.abs(got[i] - ref).max() <= 1e-12 * np.abs(ref).max()


def test_shifted_plant_realizes_the_factor():
    """The state-space P_h equals, at each frequency, P's real channel closed through Θ(jω) in
    scattering form, solved here from the chain relations (a, b) = Θ (z/β, w) directly
    (1e-9 relative: realizations of different orders of one transfer matrix)."""
    rng = np.random.default_rng(1)
    np.random.seed(1)      # control.rss draws from numpy's global generator (else the plant depends on test order)
    P = control.rss(4, 3, 3)
    P = control.ss(P.A - 0.5 * np.eye(4), P.B, P.C, P.D)    # stable, so every response is finite
    poles = np.array([0.3, 1.0, 3.0])
    alpha = rng.uniform(-2, 2, 3)
    th = j_factor(alpha, poles)
    beta = 0.8
    Ph = shifted_plant(P, 0, th, beta)
    A, B, F = th
    for w in (0.05, 0.7, 2.0, 30.0):
        Pw = frequency_response(P, [w])[0]
        T = np.eye(2) + F @ np.linalg.solve(1j * w * np.eye(A.shape[0]) - A, B)
        # unknowns: all P inputs u (with u_0 = w the real channel's input) given b and u_1, u_2:
        # b = T21 z0/β + T22 u0, z0 = Pw[0] u  =>  solve for u0, then a' = β (T11 z0/β + T12 u0)
        ref = np.zeros((3, 3), complex)
        for j in range(3):
            ext = np.zeros(3, complex)
            ext[j] = 1.0                        # column j: b (j = 0) or the other inputs
            # u = [u0, ext1, ext2]; b = ext0 = T21/β Pw[0]·u + T22 u0 (linear in u0)
            row = Pw[0]
            coef = T[1, 0] / beta * row[0] + T[1, 1]
            u0 = (ext[0] - T[1, 0] / beta * (row[1] * ext[1] + row[2] * ext[2])) / coef
            u = np.array([u0, ext[1], ext[2]])
            y = Pw @ u
            ref[:, j] = y
            ref[0, j] = beta * (T[0, 0] * y[0] / beta + T[0, 1] * u0)
        got = frequency_response(Ph, [w])[0]
        assert np.abs(got - ref).max() <= 1e-9 * max(1.0, np.abs(ref).max())


def test_start_fits_are_the_best_iterations_fits():
    """The first D,G-K D step is warm-started from the fits the start's *best* controller was
    synthesized with (not the last iteration's, not the unscaled first step's)."""
    w = np.logspace(-1, 1, 20)
    f_a = fit_dscale(w, 1.0 + w, order=1)
    f_b = fit_dscale(w, 2.0 / (1.0 + w), order=1)

    def it(i, fits):
        return DKIteration(i, 1.0, 1.0, 1.0, 2, (0,), "optimal", fits=fits)

    iters = (it(0, (None, None)), it(1, (f_a, None)), it(2, (f_b, None)))
    res = DKResult(K=control.ss([], [], [], [[1.0]]), mu_peak=1.0, mu=None, iterations=iters, best_iteration=1,
                   status="converged", wall_time_s=0.0)
    got = start_fits(res)
    assert got is not None and got[0] is f_a and got[1] is None
    # the best controller was the unscaled first K step: nothing to warm-start from
    assert start_fits(DKResult(K=res.K, mu_peak=1.0, mu=None, iterations=iters, best_iteration=0,
                               status="converged", wall_time_s=0.0)) is None


def test_dgk_refuses_a_structure_without_real_blocks():
    P = control.ss(-np.eye(1), np.ones((1, 2)), np.ones((2, 1)), np.zeros((2, 2)))
    with pytest.raises(SystemShapeError, match="real scalar"):
        dgk_iteration(P, 1, 1, [(1, 1)])
    with pytest.raises(SystemShapeError, match="size 1"):
        dgk_iteration(control.ss(-np.eye(1), np.ones((1, 3)), np.ones((3, 1)), np.zeros((3, 3))), 1, 1,
                      [(-2, 0)])


# ---------------------------------------------------------------------------
# synthesis (slow)
# ---------------------------------------------------------------------------
def _design_case(fname, dgk_steps=4):
    design = load(ROOT / "designs" / fname)
    prob = problem(design)
    blocks = [tuple(b) for b in prob.robust_performance_blocks]
    cover = [b.mussv() for b in complex_cover(as_block_structure(blocks)).blocks]
    # the complex-cover D-K controller (complex μ chooses it) is the D,G-K's start
    dkc = dk_iteration(prob.P, prob.nmeas, prob.ncon, cover, max_iter=6, final_adaptive=False)
    dg = dgk_iteration(prob.P, prob.nmeas, prob.ncon, blocks, max_iter=dgk_steps, start=dkc)
    return design, prob, blocks, dkc, dg


@pytest.fixture(scope="module")
def barros():
    # up to twenty D,G-K steps, as benchmarks/bench_dgk.py (each ~27 s CPU; the K steps are the
    # central controllers of the D,G-scaled 34-state plant; mixed μ crosses 1 at the thirteenth)
    return _design_case("barros_mixed_mu.toml", dgk_steps=20)


@pytest.fixture(scope="module")
def two_mass():
    return _design_case("two_mass_spring.toml")


def _sweep_max_re(design, K, pname, n=201):
    """Max Re λ of F_l(P(k), K) with the plant rebuilt from the design file at each stiffness."""
    spec = next(q for q in design.general.parameters if q.name == pname)
    worst = -np.inf
    for v in np.linspace(spec.lo, spec.hi, n):
        pk = problem(design, parameters={pname: float(v)})
        worst = max(worst, float(np.linalg.eigvals(np.asarray(lft_lower(pk.P, K, 1, 1).A)).real.max()))
    return worst


def _real_channel(blocks):
    bs = as_block_structure(blocks)
    i = [k for k, b in enumerate(bs.blocks) if b.kind == "real"][0]
    return i, bs.m_row_slices()[i].start


@pytest.mark.slow
def test_barros_reproduces_the_published_verdicts(barros):
    """MATLAB's example (Barros, Fekri & Athans 2005): the complex-μ design fails robust
    performance (μ > 1, worst-case gain 2.2), the mixed-μ design passes (μ < 1, worst-case gain
    0.88). Verdicts against 1; the gains' values depend on the controller each tool finds (ours
    are in benchmarks/results/dgk.md), so the test asserts what the verdicts imply: the mixed
    design's worst-case gain below 1 and never above its μ (main-loop theorem), the complex
    design's above 1."""
    design, prob, blocks, dkc, dg = barros
    assert dkc.ok and dg.ok
    unc = [b for b in blocks[:-1]]
    wgrid = np.logspace(-3, 4, 300)
    # complex-cover design: mixed μ of its loop above 1, and a perturbation in the set attains gain > 1
    Nc = lft_lower(prob.P, dkc.K, 1, 1)
    assert dg.cover.K is dkc.K
    assert dg.cover_mu_peak_lower > 1.0     # certified lower bound: μ > 1 is proved, not estimated
    wc_c = worst_case_gain(Nc, unc, omega=wgrid)
    assert wc_c.gain > 1.0
    # D,G-K design: μ < 1 proved on every frequency
    assert dg.mu_peak < 1.0 and dg.mu_peak_lower <= dg.mu_peak
    assert np.isfinite(dg.certified_bound) and dg.certified_bound < 1.0
    Ng = lft_lower(prob.P, dg.K, 1, 1)
    wc_g = worst_case_gain(Ng, unc, omega=wgrid)
    assert wc_g.gain < 1.0
    assert wc_g.gain <= dg.certified_bound * (1 + 1e-6)   # a gain attained cannot exceed the proved bound
    # strictly below the complex-cover controller's mixed μ (1e-3: beyond the bounds' 1e-4 rtol)
    assert dg.mu_peak < dg.cover_mu_peak * (1 - 1e-3)


@pytest.mark.slow
def test_barros_mixed_design_passes_on_the_adaptive_grid(barros):
    """The published verdicts as far as they are met: the complex-cover design's mixed μ is above
    1 by its certified lower bound (a perturbation in the set destroys the performance) and a
    stiffness value with unmodelled Δ attains a gain above 1; the D,G-K design's mixed μ upper
    bound is below 1 at every frequency of the adaptive grid, the worst-case gain attained by
    explicit perturbations is below 1 and not above that bound (main-loop theorem; 1e-6 for the
    bound's rounding), and its μ is strictly below the complex-cover controller's (1e-3: beyond
    the bounds' 1e-4 rtol). MATLAB's published worst-case gains are 2.2 (complex) and 0.88 (mixed);
    ours, 2.001 and 0.945, come from the controllers this iteration finds."""
    design, prob, blocks, dkc, dg = barros
    assert dkc.ok and dg.ok and dg.cover.K is dkc.K
    unc = [b for b in blocks[:-1]]
    wgrid = np.logspace(-3, 4, 300)
    assert dg.cover_mu_peak_lower > 1.0
    assert worst_case_gain(lft_lower(prob.P, dkc.K, 1, 1), unc, omega=wgrid).gain > 1.0
    assert dg.mu_peak < 1.0 and dg.mu_peak_lower <= dg.mu_peak
    wc_g = worst_case_gain(lft_lower(prob.P, dg.K, 1, 1), unc, omega=wgrid)
    assert wc_g.gain < 1.0 and wc_g.gain <= dg.mu_peak * (1 + 1e-6)
    assert dg.mu_peak < dg.cover_mu_peak * (1 - 1e-3)


@pytest.mark.slow
def test_barros_dgk_controller_is_stable_over_the_stiffness_range(barros):
    """Stable at 201 stiffness values k1 ∈ [1.2, 2.8] (the plant rebuilt from the design file at
    each), and the exact real margin of the stiffness channel above 1 (the whole range)."""
    design, prob, blocks, dkc, dg = barros
    assert _sweep_max_re(design, dg.K, "k1") < 0
    _, ch = _real_channel(blocks)
    N = lft_lower(prob.P, dg.K, 1, 1)
    assert real_stability_margin(N[ch, ch], [(-1, 0)]).margin > 1.0


@pytest.mark.slow
def test_two_mass_dgk_below_the_complex_cover_controller(two_mass):
    """On the two-mass spring the D,G-K controller's mixed μ (adaptive grid, certified) is
    strictly below the complex-cover D-K controller's, and it is stable over k ∈ [0.8, 1.2]."""
    design, prob, blocks, dkc, dg = two_mass
    assert dkc.ok and dg.ok
    assert dg.cover.K is dkc.K
    # both on the D,G-K loop's adaptive grid (1e-3: beyond the bounds' 1e-4 rtol)
    assert dg.mu_peak < dg.cover_mu_peak * (1 - 1e-3)
    assert dg.mu_peak_lower <= dg.mu_peak
    assert _sweep_max_re(design, dg.K, "k") < 0
    _, ch = _real_channel(blocks)
    assert real_stability_margin(lft_lower(prob.P, dg.K, 1, 1)[ch, ch], [(-1, 0)]).margin > 1.0
