"""Tests for workbench.lti.norms: H-infinity norm, lower LFT, stability checks.

Tolerances: hinf_norm is run at rtol=1e-7, which certifies the value to
within 2e-7 relative; python-control's AB13DD is run at tol=1e-10.  The
comparison uses 1e-6 relative (5x the certified band, covering AB13DD's own
round-off on lightly damped random systems).
"""


import numpy as np
import pytest
import control

from workbench.errors import SystemShapeError
from workbench.lti.freq import frequency_response
from workbench.lti.norms import (IllPosedInterconnectionError, hinf_norm, is_stable, lft_lower, max_real_pole,
                                response_accuracy, response_agreement)
from tests.exact import exact_dc

RTOL = 1e-6


def _random_stable(rng, discrete=False):
    n = int(rng.integers(1, 9))
    p = int(rng.integers(1, 4))
    m = int(rng.integers(1, 4))
    G = control.drss(n, p, m) if discrete else control.rss(n, p, m)
    D = G.D if rng.random() < 0.5 else np.zeros((p, m))
    return control.ss(G.A, G.B, G.C, D, 0.01 if discrete else 0)


def _sweep_lower_bound(G, n=4000):
    """Max singular value over a dense grid: a lower bound of the norm."""
    if G.dt:
        w = np.linspace(0, np.pi / G.dt, n)
        z = np.exp(1j * w * G.dt)
    else:
        w = np.concatenate([[0.0], np.logspace(-4, 4, n)])
        z = 1j * w
    return max(np.linalg.svd(np.atleast_2d(G(zz)), compute_uv=False)[0] for zz in z)


@pytest.mark.parametrize("discrete", [False, True])
def test_hinf_norm_matches_ab13dd_and_bounds_sweep(discrete):
    rng = np.random.default_rng(1234 + discrete)
    np.random.seed(99 + discrete)   # control.rss/drss draw from numpy's global generator
    for _ in range(40):
        G = _random_stable(rng, discrete)
        ours = hinf_norm(G, rtol=1e-7)
        ref = control.norm(G, "inf", tol=1e-10)
        assert ours.value == pytest.approx(ref, rel=RTOL)
        # Never below a dense sweep (the sweep can only miss the peak).
        assert ours.value >= _sweep_lower_bound(G, 800) * (1 - RTOL)
        # The value is attained at the reported frequency.
        if np.isfinite(ours.peak_omega):
            s = G(np.exp(1j * ours.peak_omega * G.dt)) if discrete else G(1j * ours.peak_omega)
            assert np.linalg.svd(np.atleast_2d(s), compute_uv=False)[0] == pytest.approx(ours.value, rel=1e-9)


def test_lightly_damped_peak_found():
    # zeta = 1e-4 at 1000 rad/s: peak 1/(2 zeta) = 5000, far narrower than any grid.
    wn, z = 1000.0, 1e-4
    G = control.ss(control.tf([wn**2], [1, 2 * z * wn, wn**2]))
    r = hinf_norm(G)
    exact = 1 / (2 * z * np.sqrt(1 - z**2))
    assert r.value == pytest.approx(exact, rel=1e-6)
    assert r.peak_omega == pytest.approx(wn * np.sqrt(1 - 2 * z**2), rel=1e-6)


def test_unstable_and_axis_poles_give_inf():
    assert hinf_norm(control.ss(control.tf([1], [1, -1]))).value == np.inf
    assert hinf_norm(control.ss(control.tf([1], [1, 0]))).value == np.inf          # integrator
    assert hinf_norm(control.ss(control.tf([1], [1, 0, 4]))).value == np.inf       # poles at +-2j
    assert hinf_norm(control.ss([[1.01]], [[1]], [[1]], [[0]], 0.1)).value == np.inf  # |z| > 1
    # uncontrollable unstable mode: internal stability counts
    G = control.ss(np.diag([-1.0, 2.0]), [[1], [0]], [[1, 0]], [[0]])
    assert hinf_norm(G).value == np.inf
    assert not is_stable(G)
    assert max_real_pole(G) == pytest.approx(2.0)


def test_near_integrator_is_stable_and_large():
    # G_nom of the paper (Eq. 17) has a pole at -1e-5: stable, |G(0)| = 4775/(1e-5*119360)
    G = control.ss(control.tf([4775], np.polymul([1, 1e-5], [1, 464, 119360])))
    r = hinf_norm(G)
    assert r.value == pytest.approx(4775 / (1e-5 * 119360), rel=1e-6)


def test_static_gain_and_discrete_peak_at_nyquist():
    assert hinf_norm(control.ss([], [], [], [[3.0, 4.0]])).value == pytest.approx(5.0)
    G = control.ss([[-0.5]], [[1]], [[1]], [[0]], 1.0)   # 1/(z + 0.5): peak 2 at z = -1
    r = hinf_norm(G)
    assert r.value == pytest.approx(2.0, rel=1e-9)
    assert r.peak_omega == pytest.approx(np.pi, rel=1e-6)


def test_lft_lower_against_feedback_and_d22():
    rng = np.random.default_rng(7)
    np.random.seed(7)
    G = control.rss(4, 3, 3)
    K = control.rss(2, 1, 1)
    P = control.ss(G.A, G.B, G.C, rng.standard_normal((3, 3)) * 0.3)
    CL = lft_lower(P, K, 1, 1)
    # Reference: feedback of the u -> y channel, evaluated pointwise.
    for w in (0.0, 0.7, 3.0, 40.0):
        Pw = P(1j * w)
        Kw = np.atleast_2d(K(1j * w))
        ref = Pw[:2, :2] + Pw[:2, 2:] @ Kw @ np.linalg.solve(np.eye(1) - Pw[2:, 2:] @ Kw, Pw[2:, :2])
        np.testing.assert_allclose(CL(1j * w), ref, rtol=1e-9, atol=1e-12)
    assert CL.nstates == 6


def test_lft_lower_ill_posed_and_shapes():
    P = control.ss([[-1.0]], [[1.0, 1.0]], [[1.0], [1.0]], [[0.0, 1.0], [1.0, 0.5]])
    with pytest.raises(IllPosedInterconnectionError, match="I - D22"):
        lft_lower(P, control.ss([], [], [], [[2.0]]), 1, 1)   # 1 - 0.5*2 = 0
    with pytest.raises(SystemShapeError, match="K must have 1 inputs"):
        lft_lower(P, control.ss([], [], [], [[1.0, 1.0]]), 1, 1)
    with pytest.raises(SystemShapeError, match="nmeas=2"):
        lft_lower(P, control.ss([], [], [], [[1.0]]), 2, 1)


def test_response_accuracy_benign_and_stiff():
    """The refinement estimate is at rounding level for a benign system and
    reports a large error where the double-precision response is wrong: a
    lightly damped mode behind a near-cancelling stiff pair."""
    from workbench.lti.norms import response_accuracy
    benign = control.ss(control.tf([1, 2], [1, 0.4, 4]))
    err, _ = response_accuracy(benign, np.logspace(-2, 2, 30))
    assert err < 1e-13
    # G(s) = b (1/(s+1) - 1/(s+1+d)), b = 1e12, d = 1e-12: the O(1) output is
    # the difference of two O(1e12) states, so double precision keeps only
    # ~4 of its digits (the extended-precision refinement keeps ~7).
    big = 1e12
    A = np.array([[-1.0, 0.0], [0.0, -1.0 - 1e-12]])
    B = np.array([[big], [big]])
    C = np.array([[1.0, -1.0]])
    stiff = control.ss(A, B, C, [[0.0]])
    err, _ = response_accuracy(stiff, [0.0, 1.0])
    assert err > 1e-6


def test_verification_rejects_an_unreliable_response(monkeypatch):
    from workbench.synthesis import result as synthesis_result
    from workbench.synthesis.strategy import hinfsyn_lmi
    # verify() looks response_accuracy up in workbench.synthesis.result
    monkeypatch.setattr(synthesis_result, "response_accuracy", lambda *a, **k: (1e-3, 1.0))
    P = control.ss(-1, [[1, 1]], [[1], [1]], [[0, 1], [1, 0]])
    res = hinfsyn_lmi(P, 1, 1)
    assert not res.ok and res.status in ("verification_failed", "solver_error")
    assert "cannot be evaluated reliably in double precision" in res.reason


def test_response_agreement_sees_what_the_verification_solve_does_not():
    """Two slow modes (−1e-6, −1.5e-6) with residues 1e-6 of the generic, in a dense basis, then
    the states scaled by 1e7 / 1e-7: the verification's refined direct solve (response_accuracy)
    still reports ~1e-10, while the Hessenberg evaluation at ω = 0 is off. response_agreement's
    number is that error measured against the exact rational value of the same float
    realization (within 1 %: the refined solve is exact to ~1e-11 here), above 1e-5; the
    unscaled realization agrees to 1e-9."""
    rng = np.random.default_rng(0)
    lam = np.array([-1e-6, -1.5e-6, -1.0, -3.0])
    V = rng.standard_normal((4, 4))
    W = np.linalg.inv(V)
    A = V @ np.diag(lam) @ W
    B = rng.standard_normal((4, 1))
    CV = rng.standard_normal((1, 4))
    CV[0, :2] *= 1e-6
    C = CV @ W
    well = control.ss(A, B, C, [[0.0]])
    assert response_agreement(well, [0.0, 1e-6, 1.0])[0] <= 1e-9
    T = np.diag([1e7, 1e7, 1e-7, 1.0])
    bad = control.ss(T @ A @ np.linalg.inv(T), T @ B, C @ np.linalg.inv(T), [[0.0]])
    Ab, Bb, Cb, Db = (np.asarray(x, float) for x in (bad.A, bad.B, bad.C, bad.D))
    exact = exact_dc(Ab, Bb, Cb, Db)
    hess_err = abs(frequency_response(bad, [0.0])[0, 0, 0] - exact[0, 0]) / abs(exact[0, 0])
    agree, w = response_agreement(bad, [0.0, 1e-6, 1.0])
    assert response_accuracy(bad, [0.0, 1e-6, 1.0])[0] <= 1e-8
    assert w == 0.0 and agree > 1e-5
    assert abs(agree - hess_err) <= 0.01 * hess_err
    with pytest.raises(SystemShapeError):
        response_agreement(control.ss(bad.A * 0.1, bad.B, bad.C, bad.D, 0.1), [0.0])
