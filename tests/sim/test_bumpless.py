"""workbench.sim.bumpless: latent tracking (Eqs. 22-24) and reference conditioning (Eq. 25)."""

import math

import numpy as np
import pytest

from workbench.sim.bumpless import conditioning, handback_feedback, latent_tracking
from workbench.sim.linear import zoh
from workbench.sim.ops import NUMPY


def test_latent_tracking_two_input_plant():
    """Sec. 7.2 MIMO: one latent loop per plant input (2 here) makes the latent
    2x2 controller track the active one; the switch bump is >= 10x smaller."""
    h = 1e-3
    A = np.array([[-1.0, 0.5], [0.0, -2.0]])
    B = np.array([[1.0, 0.2], [0.3, 1.0]])
    Ad, Bd = zoh(A, B, h)
    # latent controller: integral-like 2x2 (input r_in - y, output u)
    AL, BL = zoh(-0.5 * np.eye(2), np.array([[4.0, 1.0], [-1.0, 3.0]]), h)
    CL = np.eye(2)
    K_A = np.array([[2.0, 0.0], [0.5, 1.5]])
    trip = {"F_L": 1.0, "T_L": 20.0, "Q_L": 1.0}

    def run(bumpless):
        x, xL, rmem = np.zeros((2, 1)), np.zeros((2, 1)), np.zeros((2, 1))
        us = []
        k0 = 3000
        for k in range(6000):
            t = k * h
            ref = np.array([[np.sin(2 * np.pi * 0.7 * t)], [0.5 * np.cos(2 * np.pi * 1.3 * t)]])
            y = x
            u_A = K_A @ (ref - y)
            u_L = CL @ xL
            if k < k0:
                free = CL @ (AL @ xL + BL @ (ref - y))
                G = CL @ BL
                r = latent_tracking(u_A, free, G, trip, NUMPY) if bumpless else np.zeros((2, 1))
                u = u_A
            else:
                r = conditioning(rmem, 10.0, h) if bumpless else np.zeros((2, 1))
                u = u_L
            rmem = r
            xL = AL @ xL + BL @ (ref - y + r)
            x = Ad @ x + Bd @ u
            us.append(u[:, 0])
        us = np.array(us)
        return np.max(np.abs(np.diff(us[k0 - 2:k0 + 3], axis=0)))

    j_off, j_on = run(False), run(True)
    assert j_off >= 10 * j_on, (j_off, j_on)


def test_conditioning_decay():
    assert conditioning(2.0, 10.0, 0.01) == pytest.approx(2.0 * math.exp(-0.1))


def test_handback_feedback_moves_only_the_integrator():
    """The hand-back feedback ``F`` on the paper's plant (Eq. 3, ZOH at 0.5 ms): ``Ad + Bd F`` has
    ``Ad``'s eigenvalues with the free integrator's (exactly 1) replaced by ``e^{-lambda h}``. The
    reference is the specification itself, checked on the eigenvalues of the closed matrix
    (tolerance 1e-9: place_poles' pole accuracy on a 3x3 problem of condition ~1e3)."""
    h, lam = 5e-4, 10.0
    a1, a2, b = 464.0, 119360.0, 4775.0
    A = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [0.0, -a2, -a1]])
    Bc = np.array([[0.0], [0.0], [b]])
    Ad, Bd = zoh(A, Bc, h)
    F = handback_feedback(Ad, Bd, lam, h)
    assert F.shape == (1, 3)
    ev_open = np.linalg.eigvals(Ad)
    want = sorted([math.exp(-lam * h)] + [complex(v) for v in ev_open if abs(v - 1.0) > 1e-6], key=lambda z: (z.real, z.imag))
    got = sorted(np.linalg.eigvals(Ad + Bd @ F), key=lambda z: (z.real, z.imag))
    assert np.allclose(got, want, atol=1e-9)
