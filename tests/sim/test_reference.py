"""workbench.sim.reference: the skyhook reference of Eq. 2 / Eq. 18 against its transfer function."""

import numpy as np
import pytest

from workbench.design.model import load
from workbench.errors import DesignError
from workbench.lti.realize import TFSpec
from workbench.sim.reference import guard_prefilter, reference_tf

D = load("designs/zhang2005.toml")


def test_reference_is_eq2_times_bandpass():
    f = np.array([1.0, 5.0, 10.0, 20.0])
    s = 2j * np.pi * f
    wl, wh = (2 * np.pi * x for x in D.reference.bandpass_hz)
    bp = s * wh / ((s + wl) * (s + wh))
    g = reference_tf(D, "eq2")(s)
    np.testing.assert_allclose(g, bp * D.reference.G_ref_eq2(s), rtol=1e-10)


def _step_response(F, n):
    x, y = np.zeros((F.n, 1)), []
    for _ in range(n):
        y.append(float((F.C @ x + F.D)[0, 0]))
        x = F.A @ x + F.B
    return np.array(y)


def test_guard_prefilter_moves_g_m_s_zeros_with_its_dc_gain_and_is_exact_at_the_samples():
    """F = B_m' B_m(0) / (B_m B_m'(0)) for the tuned G_m (zeros -1.2, -130) and the paper's zeros (-1.6,
    -100): its ZOH equals the continuous step response at the sample instants (the defining property
    of the ZOH), with the continuous one from partial fractions, y(t) = 1 + sum_i r_i e^{p_i t},
    r_i = F(s) (s - p_i) / s at s = p_i. 1e-12: rounding of a 2-state recursion over 2 s."""
    G_m = load("designs/zhang2005_tuned.toml").mrac.G_m
    new, h = (-1.6, -100.0), 5e-4
    F = guard_prefilter(G_m, new, h)
    poles = [z.real for z in G_m.zeros]                 # -1.2, -130
    k = np.prod([-p for p in poles]) / np.prod([-z for z in new])
    t = np.arange(4000) * h
    y = np.ones_like(t)
    for i, p in enumerate(poles):
        other = [q for j, q in enumerate(poles) if j != i]
        r = k * np.prod([p - z for z in new]) / (p * np.prod([p - q for q in other]))
        y += r * np.exp(p * t)
    np.testing.assert_allclose(_step_response(F, t.size), y, rtol=0, atol=1e-12)
    assert y[0] == pytest.approx(k, rel=1e-12)          # biproper: the step's jump is F(inf) = k


@pytest.mark.parametrize("zeros, match", [((-1.6,), "as many zeros"), ((-1.6, -100.0, -5.0), "as many zeros")])
def test_guard_prefilter_refuses_another_number_of_zeros(zeros, match):
    with pytest.raises(DesignError, match=f"supervisor.guard_zeros.*{match}"):
        guard_prefilter(load("designs/zhang2005_tuned.toml").mrac.G_m, zeros, 5e-4)


def test_guard_prefilter_needs_real_negative_zeros_of_g_m():
    g = TFSpec((complex(-1.0, 2.0), complex(-1.0, -2.0)), (-10.0, -20.0, -30.0), 6000.0)
    with pytest.raises(DesignError, match="supervisor.guard_zeros.*real and negative"):
        guard_prefilter(g, (-1.6, -100.0), 5e-4)
