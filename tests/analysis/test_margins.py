"""Tests of workbench.analysis.margins, cross-checked against python-control.

Tolerances: classical margins come from control.stability_margins itself, so
they are compared with control.margin to 1e-9; the disk margin is an
independent computation (refined peak of |S − ½|) compared with
control.disk_margins on a 4000-point grid to 2e-3 (the grid's resolution of
a ζ ≈ 0.1 peak) and to 1e-7 on the same grid plus our peak frequency, and with the closed form for L = 1/s.
"""

from __future__ import annotations

import numpy as np
import pytest
import control
from scipy.optimize import minimize_scalar

from workbench.errors import SystemShapeError
from workbench.analysis.margins import break_loop, disk_margin, loop_margins, robust_report
from workbench.lti.freq import frequency_response


LOOPS = [
    control.tf([4.0], [1.0, 1.0, 0.0]),
    control.tf([6.0], [1.0, 3.0, 3.0, 1.0]),            # finite gain margin (8/6)
    control.tf([1.0, 2.0], [1.0, 0.5, 4.0, 0.0]) * 0.8,
]


@pytest.mark.parametrize("L", LOOPS)
def test_classical_margins_match_control(L):
    m = loop_margins(L)
    gm, pm, wpc, wgc = control.margin(L)
    assert m.closed_loop_stable
    if np.isfinite(gm):
        assert np.isclose(m.gain_margin_db, 20 * np.log10(gm), rtol=1e-9)
        assert np.isclose(m.phase_crossover, wpc, rtol=1e-9)
    else:
        assert m.gain_margin_db == np.inf
    assert np.isclose(m.phase_margin_deg, pm, rtol=1e-9)
    assert np.isclose(m.gain_crossover, wgc, rtol=1e-9)


@pytest.mark.parametrize("L", LOOPS)
def test_disk_margin_matches_control_disk_margins(L):
    w = np.logspace(-3, 3, 4000)
    m = loop_margins(L, omega=w)
    a, g, p = control.disk_margins(L, w)
    assert np.isclose(m.disk.alpha, a, rtol=2e-3)       # grid spacing 0.35 %, peaks with ζ ≈ 0.1
    assert m.disk.alpha <= a * (1 + 1e-9)  # refined peak is never smaller than the grid peak
    # on a grid that contains our refined peak frequency the two agree to rounding
    a2, g2, p2 = control.disk_margins(L, np.append(w, m.disk.frequency))
    assert np.isclose(m.disk.alpha, a2, rtol=1e-7)
    assert np.isclose(m.disk.gain_margin_db, g2, rtol=1e-6)
    assert np.isclose(m.disk.phase_margin_deg, p2, rtol=1e-6)
    # disk margins are never larger than classical ones (the disk includes pure gain/phase changes)
    assert m.disk.gain_margin_db <= m.gain_margin_db + 1e-9
    assert m.disk.phase_margin_deg <= m.phase_margin_deg + 1e-9


def test_disk_margin_integrator_closed_form():
    """L = 1/s: S = s/(s+1), |S − ½| = ½ everywhere → α = 2, DPM = 90°, DGM = ∞."""
    d = disk_margin(control.tf([1.0], [1.0, 0.0]), np.logspace(-2, 2, 50))
    assert np.isclose(d.alpha, 2.0, rtol=1e-9)
    assert np.isclose(d.phase_margin_deg, 90.0, rtol=1e-9)
    assert d.gain_margin_db == np.inf


def test_mimo_disk_margin_and_loop_at_a_time():
    P = control.ss([[0, 10], [-10, 0]], np.eye(2), [[1, 10], [-10, 1]], 0)
    K = control.ss([], [], [], [[1, -2], [0, 1]])
    L = P * K
    w = np.logspace(-1, 3, 1001)
    d = disk_margin(L, w)
    # the minimum of this textbook loop is at DC, below the given grid: the peak at the
    # grid's bottom adds ω = 0, where the margin equals the closed form of the 2x2 μ
    assert d.frequency == 0.0
    assert np.isclose(d.alpha, 1.0 / mu2_diag(_s_minus_half(L, 0.0)), rtol=1e-6)
    a, _, _ = control.disk_margins(L, w)  # SLICOT AB13MD upper bound: same D-scaled bound
    assert d.alpha < a * (1 - 1e-3)        # python-control on the grid alone is optimistic (0.2 %)
    a0, _, _ = control.disk_margins(L, np.append(w, 0.0))
    assert np.isclose(d.alpha, a0, rtol=1e-4)
    # loop-at-a-time on channel 0 equals the SISO loop built by closing channel 1 by hand
    L0 = break_loop(L, 0)
    I = control.ss([], [], [], [[1.0]])
    ref = L[0, 0] - L[0, 1] * control.feedback(I, L[1, 1]) * L[1, 0]
    ww = np.logspace(-1, 2, 30)
    assert np.allclose(frequency_response(L0, ww), frequency_response(ref, ww), rtol=1e-7, atol=1e-9)
    m = loop_margins(L, channel=0, omega=w)
    assert m.channel == 0 and m.disk.alpha >= d.alpha * (1 - 1e-6)  # one loop is easier than all
    with pytest.raises(SystemShapeError, match="channel"):
        loop_margins(L)


def test_robust_report_on_paper_shaped_loop():
    np.random.seed(3)      # control.rss draws from numpy's global generator: without this the
    # system (and the test) changed from run to run
    sys = control.rss(12, 3, 5, strictly_proper=False)
    sys = control.ss(sys.A - (max(0, np.linalg.eigvals(sys.A).real.max()) + 0.5) * np.eye(12),
                     sys.B, sys.C, sys.D)
    kw = dict(perf_rows=[1, 2], perf_cols=[1, 2, 3, 4], unc_rows=[0], unc_cols=[0])
    r1 = robust_report(sys, [(1, 1)], **kw)
    r2 = robust_report(sys, [(1, 1), (4, 2)], **kw)
    assert np.isclose(r1.rp_peak, r2.rp_peak, rtol=1e-6)
    w = r1.omega
    F = frequency_response(sys, w)
    # RS of a 1x1 block is |N_00|; RP ≥ max(RS, NP) pointwise
    assert np.allclose(r1.robust_stability.upper, np.abs(frequency_response(sys[0, 0], r1.robust_stability.omega)[:, 0, 0]),
                       rtol=1e-9)
    assert np.isclose(r1.stability_margin, 1 / r1.robust_stability.peak_upper)
    assert np.allclose(r1.nominal_performance, np.linalg.norm(F[:, 1:3, 1:5], 2, axis=(1, 2)))
    assert r1.rp_peak >= max(r1.nominal_performance_peak, r1.robust_stability.peak_upper) * (1 - 1e-9)
    with pytest.raises(SystemShapeError):
        robust_report(sys, [(2, 2)], **kw)
    with pytest.raises(SystemShapeError, match="out of range"):
        robust_report(sys, [(1, 1)], perf_rows=[1, 3], perf_cols=[1, 2, 3, 4], unc_rows=[0], unc_cols=[0])


def test_robust_report_says_over_what_set_each_number_holds():
    """Grid numbers are stated as holding at the grid's points (its size and span from the
    report's own grid), certificates on [omega_from, inf) only when they are ok, and an array
    response (no system) is not certified."""
    np.random.seed(3)      # control.rss draws from numpy's global generator
    sys = control.rss(6, 3, 3, strictly_proper=False)
    sys = control.ss(sys.A - (max(0, np.linalg.eigvals(sys.A).real.max()) + 0.5) * np.eye(6), sys.B, sys.C, sys.D)
    kw = dict(perf_rows=[1, 2], perf_cols=[1, 2], unc_rows=[0], unc_cols=[0])
    r = robust_report(sys, [(1, 1)], **kw)
    h = r.holds_over()
    n = len(r.robust_stability.omega)
    assert f"the {n} grid frequencies" in h["stability_margin"] and "not between" in h["stability_margin"]
    assert f"the {len(r.robust_performance.omega)} grid frequencies" in h["rp_peak"]
    for key, c in (("stability_certificate.margin", r.stability_certificate),
                   ("performance_certificate.bound", r.performance_certificate)):
        assert (h[key].startswith("every frequency of [") if c.ok else h[key].startswith("not certified"))
    ra = robust_report(frequency_response(sys, r.omega), [(1, 1)], omega=r.omega, **kw)
    assert ra.holds_over()["performance_certificate.bound"].startswith("not certified")


def test_classical_margins_on_the_paper_loop_match_a_dense_frd():
    """control.stability_margins on the paper's high-order state-space loop
    returns inf for both margins (polynomial conversion); ours must agree
    with python-control's FRD-based margins on a dense grid."""
    import control

    from workbench.analysis.report import plant_input_loop
    from workbench.design.model import load
    from workbench.synthesis.strategy import hinfsyn_lmi
    from workbench.plant import generalized_plant
    from workbench.analysis.margins import loop_margins

    from pathlib import Path

    d = load(Path(__file__).resolve().parents[2] / "designs" / "zhang2005.toml")
    K = hinfsyn_lmi(generalized_plant(d), 2, 1).K
    L = plant_input_loop(d, K)
    lm = loop_margins(L)
    w = np.logspace(-3, 5, 20000)
    gm, pm, _, wpc, wgc, _ = control.stability_margins(control.frd(L, w))
    # FRD interpolates linearly between 20000 log-spaced points: 1e-3 relative
    assert lm.phase_margin_deg == pytest.approx(pm, rel=1e-3)
    assert lm.gain_margin_db == pytest.approx(20 * np.log10(gm), rel=1e-3)
    assert lm.gain_crossover == pytest.approx(wgc, rel=1e-3)
    assert lm.phase_crossover == pytest.approx(wpc, rel=1e-3)


def test_margin_results_say_whether_they_are_ok():
    good = loop_margins(control.tf([1.0], [1.0, 1.0]))
    assert good.ok and good.disk.ok and good.status == "ok"
    bad = disk_margin(control.tf([-2.0], [1.0, 1.0]))          # 1 + L = (s - 1)/(s + 1): S unstable
    assert not bad.ok and bad.status == "unstable" and bad.alpha == 0.0


def mu2_diag(M):
    """μ of a 2x2 matrix over two complex scalars, independently of workbench.analysis.mu:
    for two complex blocks μ equals its D-scaled upper bound (Doyle 1982), minimized over
    d in diag(d, 1) by a bounded scalar search after a coarse scan."""
    def f(ld):
        D = np.diag([np.exp(ld), 1.0])
        return np.linalg.norm(D @ M @ np.linalg.inv(D), 2)
    xs = np.linspace(-15, 15, 121)
    k = int(np.argmin([f(x) for x in xs]))
    r = minimize_scalar(f, bounds=(xs[max(k - 1, 0)], xs[min(k + 1, 120)]), method="bounded",
                        options={"xatol": 1e-12})
    return min(r.fun, f(xs[k]))


def _s_minus_half(L, w):
    L = control.ss(L)
    n = L.ninputs
    Lw = frequency_response(L, [w])[0]
    return np.linalg.inv(np.eye(n) + Lw) - 0.5 * np.eye(n)


def test_disk_margin_minimum_at_dc_siso():
    """L = −0.99/(s + 1): S = (s + 1)/(s + 0.01) peaks at DC, |S(0) − ½| = 99.5, but the loop's
    own pole (1 rad/s) put the old grid's bottom at 1e-2 rad/s, where |S − ½| ≈ 70.2: the
    old margin was 42 % optimistic. The classical gain margin is at DC too (1/0.99), which
    the crossings of Im L on a grid without DC never see."""
    L = control.tf([-0.99], [1.0, 1.0])
    d = disk_margin(L)
    assert d.frequency == 0.0 and np.isclose(d.alpha, 1 / 99.5, rtol=1e-12)
    dense = np.concatenate([[0.0], np.logspace(-8, 4, 20001)])
    ref = np.max(np.abs(frequency_response(control.feedback(1, L), dense)[:, 0, 0] - 0.5))
    assert np.isclose(d.alpha, 1 / ref, rtol=1e-12)
    old = 1 / np.max(np.abs(frequency_response(control.feedback(1, L), np.logspace(-2, 2, 2000))[:, 0, 0] - 0.5))
    assert old > 1.4 * d.alpha                      # what the grid without DC reported
    m = loop_margins(L)
    assert m.closed_loop_stable and m.phase_crossover == 0.0
    assert np.isclose(m.gain_margin_db, 20 * np.log10(1 / 0.99), rtol=1e-12)
    assert m.disk.gain_margin_db <= m.gain_margin_db + 1e-12


def test_disk_margin_minimum_at_dc_mimo():
    """A coupled two-input loop whose weakest channel peaks at DC, below its poles: the μ
    path must include ω = 0 and agree with the independent 2x2 μ there."""
    s = control.tf("s")
    L = control.ss(control.append(control.ss(-0.99 / (s + 1)), control.ss(2 / (s + 1))))
    L = control.ss(L.A, L.B, L.C, 0) + control.ss(control.tf([[[0.0], [0.1]], [[0.0], [0.0]]],
                                                            [[[1.0], [1.0, 1.0]], [[1.0], [1.0]]]))
    d = disk_margin(L)
    assert d.method == "mu" and d.frequency == 0.0
    assert np.isclose(d.alpha, 1.0 / mu2_diag(_s_minus_half(L, 0.0)), rtol=1e-5)
    # no frequency of a dense grid has a larger μ (within the bound's tolerance)
    dense = np.logspace(-8, 3, 200)
    worst = max(mu2_diag(_s_minus_half(L, w)) for w in dense)
    assert 1.0 / d.alpha >= worst * (1 - 1e-5)


def test_disk_margin_integrator_default_grid():
    """A loop with an integrator: L has a pole at 0 but S does not, so S(0) = 0 is evaluated
    and α is the closed form 2 of L = 1/s (|S − ½| = ½ on [0, ∞])."""
    d = disk_margin(control.tf([1.0], [1.0, 0.0]))
    assert np.isclose(d.alpha, 2.0, rtol=1e-12)
    m = loop_margins(control.tf([4.0], [1.0, 1.0, 0.0]))
    gm, pm, wpc, wgc = control.margin(control.tf([4.0], [1.0, 1.0, 0.0]))
    assert np.isclose(m.phase_margin_deg, pm, rtol=1e-9) and m.gain_margin_db == np.inf
