"""μ upper bounds certified over whole frequency intervals.

Each case puts a peak between the points of a coarse grid, where a grid-point bound misses it,
and checks the certificate against the truth found independently: the H∞ norm (Bruinsma-
Steinbuch level set) for one complex block, μ's certified lower bound on a dense grid (a
destabilising Δ exists there) for two blocks.
"""

from pathlib import Path

import control
import numpy as np
import pytest

from workbench.analysis.mu import mu_bounds
from workbench.analysis.mu_interval import NOT_CERTIFIED, axis_eigenvalues, certify_intervals, resolvent_deviation
from workbench.design.model import load
from workbench.errors import SystemShapeError
from workbench.lti.norms import hamiltonian, hinf_norm, lft_lower
from workbench.problem import problem
from workbench.synthesis.strategy import hinfsyn_lmi

RTOL = 1e-3     # certify_intervals' default first level above the grid peak


def resonance(wn=3.3, zeta=1e-3):
    return control.ss(control.tf([wn ** 2], [1, 2 * zeta * wn, wn ** 2]))


def two_modes():
    """3x3, two lightly damped modes (2 and 7 rad/s), a fixed random input/output map."""
    A = np.zeros((4, 4))
    for i, (w, z) in enumerate([(2.0, 2e-3), (7.0, 5e-3)]):
        A[2 * i:2 * i + 2, 2 * i:2 * i + 2] = [[0, 1], [-w ** 2, -2 * z * w]]
    rng = np.random.default_rng(0)
    return control.ss(A, rng.standard_normal((4, 3)), rng.standard_normal((3, 4)), 0.1 * rng.standard_normal((3, 3)))


def coarse(sys, blocks, n=9):
    return mu_bounds(sys, blocks, omega=np.logspace(-2, 2, n), adaptive=False, include_resonances=False)


def test_one_block_certificate_finds_the_peak_the_grid_misses():
    G = resonance()
    mu = coarse(G, [(1, 1)])
    true = hinf_norm(G).value                   # 500 = 1/(2 ζ sqrt(1 - ζ²))
    assert mu.peak_upper < 0.1 * true           # the grid alone is 40x optimistic here
    c = certify_intervals(G, [(1, 1)], mu)
    assert c.ok and c.omega_from == 0.0
    # sound: at or above the true sup; tight: the bisection's tolerance (rtol of the level) above it
    assert true <= c.bound <= true * (1 + 2 * RTOL)
    assert c.n_splits > 0 and c.n_raised > 0
    assert min(c.omega_raised) <= 3.3 <= 3.5     # the raised intervals are at the resonance
    assert c.margin == pytest.approx(1 / c.bound, rel=1e-15)


def test_two_blocks_certificate_bounds_the_dense_lower_bound():
    S = two_modes()
    blocks = [(1, 1), (2, 2)]
    mu = coarse(S, blocks, n=13)
    w = np.unique(np.r_[np.logspace(-1, 2, 2000), 2.0, 7.0, 2 * np.sqrt(1 - 8e-6), 7 * np.sqrt(1 - 5e-5)])
    dense = mu_bounds(S, blocks, omega=w, adaptive=False)
    assert mu.peak_upper < 0.1 * dense.peak_lower
    c = certify_intervals(S, blocks, mu)
    assert c.ok
    # μ ≥ the dense grid's certified lower bound somewhere, so the certificate must be above it;
    # and not far above the best grid-point upper bound anywhere (the certificate's rtol twice:
    # the split point's level and the bisection)
    assert dense.peak_lower <= c.bound <= dense.peak_upper * (1 + 3 * RTOL)


def test_on_the_adaptive_grid_the_first_level_holds():
    S = two_modes()
    mu = mu_bounds(S, [(1, 1), (2, 2)])
    c = certify_intervals(S, [(1, 1), (2, 2)], mu)
    assert c.ok and c.n_raised == 0
    assert c.bound == pytest.approx(mu.peak_upper * (1 + RTOL), rel=1e-12)


def test_real_blocks_certified_above_every_lower_bound():
    """Mixed structure: the D–G certificate on [0, ∞) is at least every certified lower bound
    on a dense grid (lower bounds are μ of a matrix within ε of M(jω), REAL_EPS relative)."""
    S = two_modes()
    mu = coarse(S, [(-1, 0), (2, 2)], n=5)
    c = certify_intervals(S, [(-1, 0), (2, 2)], mu)
    assert c.ok, c.reason
    dense = mu_bounds(S, [(-1, 0), (2, 2)], np.linspace(0.0, 10.0, 41), adaptive=False)
    assert c.bound >= dense.peak_lower * (1 - 1e-6)


def test_unstable_loops_are_not_certified():
    U = control.ss([[0.5]], [[1.0]], [[1.0]], [[0.0]])
    c = certify_intervals(U, [(1, 1)], mu_bounds(U, [(1, 1)], omega=[0.0, 1.0], adaptive=False))
    assert c.status == NOT_CERTIFIED and "unstable" in c.reason and c.margin == 0.0


def test_mu_of_another_system_is_refused():
    mu = coarse(resonance(), [(1, 1)])
    with pytest.raises(SystemShapeError, match="not computed for this system"):
        certify_intervals(resonance(wn=1.0, zeta=0.3) * 10, [(1, 1)], mu)


def test_resolvent_deviation_bounds_the_response_change():
    """‖M(jω) − M(jc)‖ over a dense sweep of [c − h, c + h] stays below the bound, for a loop
    with lightly damped modes at centres on and off a resonance; a wide interval gets inf."""
    S = two_modes()
    A, B, C, D = (np.asarray(x, float) for x in (S.A, S.B, S.C, S.D))
    for c, h in ((0.0, 1e-3), (2.0, 1e-4), (6.9, 1e-3), (50.0, 0.5)):
        Mc, e = resolvent_deviation(A, B, C, D, c, h)
        assert np.isfinite(e)
        w = np.linspace(max(c - h, 0.0), c + h, 401)
        dev = max(np.linalg.norm(C @ np.linalg.solve(1j * x * np.eye(4) - A, B) + D - Mc, 2) for x in w)
        assert dev <= e
    assert resolvent_deviation(A, B, C, D, 2.0, 1.0)[1] == np.inf      # h‖R‖ ≥ 1/2 near the mode


@pytest.mark.parametrize("pole", [1e-6, 1e-7, 1e-8])
def test_slow_weight_pole_next_to_dc_is_certified(pole):
    """A performance weight 0.5 (10 s + 1)/(10 s + 10 p) (Skogestad & Postlethwaite's p. 325
    shape) on a sensitivity with integral action puts a pole at −p next to ω = 0, where the
    Hamiltonian's eigenvalues near the origin fall inside its imaginary-axis tolerance and no
    level was proved on [0, ~1e-14]; the resolvent bound proves it. The certificate is at or
    above the true H∞ norm (Bruinsma–Steinbuch) and within the bisection's tolerance of it,
    and holds in a badly scaled realization (the slow state scaled by 1e6) too."""
    s = control.tf("s")
    M = control.ss(control.minreal(0.5 * (10 * s + 1) / (10 * s + 10 * pole) * s * (s + 3) / (s ** 2 + 2 * s + 4),
                                   verbose=False))
    T = np.diag([1.0, 1.0, 1e6])
    for sys in (M, control.ss(T @ M.A @ np.linalg.inv(T), T @ M.B, M.C @ np.linalg.inv(T), M.D)):
        mu = mu_bounds(sys, [(1, 1)])
        c = certify_intervals(sys, [(1, 1)], mu)
        assert c.ok, c.reason
        true = hinf_norm(sys).value
        assert true <= c.bound <= true * (1 + 2 * RTOL)


def test_skogestad_p325_controller_is_certified_on_the_whole_axis():
    """The shipped p. 325 design: its H∞ controller's robust-performance μ is certified on
    [0, ∞) (it was refused on [0, 2.4e-14] rad/s next to the weight's pole at −1e-6), at or
    above the certified lower bound and within the certificate's first level of the grid peak."""
    pr = problem(load(Path(__file__).resolve().parents[2] / "designs" / "skogestad_p325.toml"))
    K = hinfsyn_lmi(pr.synthesis_plant, pr.nmeas, pr.ncon).K
    N = lft_lower(pr.P, K, pr.nmeas, pr.ncon)
    blocks = list(pr.robust_performance_blocks)
    mu = mu_bounds(N, blocks)
    c = certify_intervals(N, blocks, mu)
    assert c.ok and c.omega_from == 0.0, c.reason
    assert mu.peak_lower <= c.bound <= mu.peak_upper * (1 + RTOL) * (1 + 1e-12)


def slow_and_fast():
    """0.7 · 1e-3/(s + 1e-3) · 1e4/(s + 1e4): a pole at −1e-3 beside one at −1e4 rad/s; peak 0.7 at ω = 0."""
    s = control.tf("s")
    return 0.7 * 1e-3 / (s + 1e-3) * 1e4 / (s + 1e4)


def test_axis_eigenvalues_are_the_exact_crossings_next_to_a_slow_pole():
    """|m(jω)| = β exactly where (ω² + 1e-6)(ω² + 1e8) = 0.49e2 / β² (a quadratic in ω²); the
    Hamiltonian's imaginary eigenvalues are that crossing (1e-6 relative: a simple eigenvalue of
    a 4x4 matrix), and above the peak there is none. A tolerance of 1e-6 of the spectral radius
    (1e4) took the real pair ±~1e-3 for a crossing at ω = 0 at every level."""
    m = control.ss(slow_and_fast())
    A, B, C, D = (np.asarray(x, float) for x in (m.A, m.B, m.C, m.D))
    beta = 0.5
    r = np.roots([1.0, 1e8 + 1e-6, 1e2 - 0.49e2 / beta ** 2])
    w_exact = np.sqrt(r[r > 0].real)
    got = axis_eigenvalues(hamiltonian(A, B, C, D, beta))
    assert got.size == 2 and np.allclose(got, w_exact[0], rtol=1e-6)      # ±jω, one crossing
    assert axis_eigenvalues(hamiltonian(A, B, C, D, 0.75)).size == 0


def triangular_mixed():
    """M = [[m1, m12], [0, m2]] over a real scalar and a complex scalar: det(I − MΔ) =
    (1 − m1 δ1)(1 − m2 δ2), so μ = max(real μ of m1, |m2|) exactly. m1 = 2.4 s/(s + 1)³ is real
    only at ω = 1/√3 (phase 90° − 3·30°), where m1 = 2.4 · 3/8 = 0.9; |m2| ≤ 0.7 (slow_and_fast).
    So sup μ = 0.9; the complex cover's is sup |m1| = 0.924. The coupling m12 = 10/(s + 1) drives
    the optimal D scales to their limit (d → 0), and m2's pole at −1e-3 sits next to ω = 0."""
    s = control.tf("s")
    parts = control.append(control.ss(2.4 * s / (s + 1) ** 3), control.ss(10.0 / (s + 1)), control.ss(slow_and_fast()))
    Cs = np.array([[1.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
    Bs = np.array([[1.0, 0.0], [0.0, 1.0], [0.0, 1.0]])
    return control.ss(parts.A, parts.B @ Bs, Cs @ parts.C, Cs @ parts.D @ Bs)


def test_mixed_certificate_proves_a_true_level_and_refuses_a_false_one():
    """Real + complex structure with exact μ = 0.9 (triangular_mixed): the default certificate
    is at or above 0.9 and within 0.5 % of it (the grid's D–G upper bound at the critical
    frequency is within the LMI's tolerance and REAL_EPS of μ, then × (1 + RTOL)); the levels 1
    and 0.95 are proved as asked; 0.89 (below the exact μ, and below the certified lower bound)
    is refused. The loop was refused outright ("no level proves the bound on [0, 2.5e-05]")
    before the crossings were counted by their own perturbation bound."""
    M = triangular_mixed()
    blocks = [(-1, 0), (1, 1)]
    mu = mu_bounds(M, blocks, omega=np.r_[0.0, np.logspace(-4, 5, 19)], adaptive=False)
    true = 0.9
    assert mu.peak_lower <= true * (1 + 1e-9)            # a certified lower bound cannot exceed μ
    c = certify_intervals(M, blocks, mu)
    assert c.ok, c.reason
    assert true <= c.bound <= true * 1.005
    for level in (1.0, 0.95):
        cl = certify_intervals(M, blocks, mu, level=level)
        assert cl.ok and cl.bound == level, cl.reason
    bad = certify_intervals(M, blocks, mu, level=0.89)
    assert bad.status == NOT_CERTIFIED and bad.margin == 0.0 and bad.level == 0.89
    with pytest.raises(ValueError, match="level"):
        certify_intervals(M, blocks, mu, level=-1.0)


def test_hessenberg_coordinates_prove_the_first_level_the_given_ones_do_not(tmp_path):
    """The robust-stability channel N[z, w] of a mass-spring-damper loop (the analysis-only design
    of tests/end_to_end/test_general_design.py) under its loop-shifted central controller, whose
    states are scaled by powers of two: in the structural minimal realization's own coordinates
    the first level is not proved on every interval (it was certified 1.2 % above the exact
    peak), in orthogonal Hessenberg coordinates it is, and certify_intervals returns that proof.
    One complex 1 × 1 block: μ = |N(jω)|, so the exact sup is the channel's H∞ norm (Bruinsma-
    Steinbuch level set, as in the first test of this file; the grid's σ̄ values are lower bounds
    of it, checked). Tolerance:
    the first level is grid_peak × (1 + 1e-3) with grid_peak ≤ the true peak, so a proof at it
    is within 1e-3 above the exact peak."""
    from tests.end_to_end.test_general_design import MSD
    from workbench.lti.realize import structural_minimal

    path = tmp_path / "ao.toml"
    path.write_text(MSD.replace("[requirements]", '[synthesis]\nuncertainty = "analysis_only"\n\n[requirements]'))
    pr = problem(load(path))
    res = hinfsyn_lmi(pr.synthesis_plant, pr.nmeas, pr.ncon)
    assert res.ok, res.reason
    channel = structural_minimal(lft_lower(pr.P, res.K, pr.nmeas, pr.ncon)[[0], [0]])
    mu = mu_bounds(channel, [(1, 1)])
    c = certify_intervals(channel, [(1, 1)], mu)
    assert c.ok and c.omega_from == 0.0
    assert c.coordinates == "hessenberg"      # the given coordinates did not prove the first level
    assert c.bound <= c.level
    exact = hinf_norm(channel).value
    assert mu.peak_upper <= exact * (1 + 1e-9)
    assert exact <= c.bound <= exact * (1 + RTOL)
