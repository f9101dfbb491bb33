"""Skyhook reference (Sec. 2).

``x_ref = G_ref(s) BP(s) y2`` with the band-pass
``BP(s) = s w_h / ((s + w_l)(s + w_h))`` (corners ``reference.bandpass_hz``)
on the measured base acceleration ``y2`` and ``G_ref`` Eq. 2 (default) or
Eq. 18. With Eq. 2 the band-pass zero at ``s = 0`` cancels the free
integrator analytically, so the realized block is stable:
``-w_h (s + 2 zeta w_n) / ((s + w_l)(s + w_h)(s^2 + 2 zeta w_n s + w_n^2))``.

:func:`guard_prefilter` (``[supervisor] guard_zeros``, not in the paper): the filter on ``x_ref`` that
makes an MRAC built for ``G_m = B_m / A_m`` (Eq. 9) track ``G_m' = B_m' / A_m`` instead.
"""

from __future__ import annotations

import math

import numpy as np

from workbench.design.reference_model import check_guard_zeros
from workbench.lti.realize import TFSpec, realize
from workbench.sim.linear import discretize

__all__ = ["reference_tf", "reference_block", "guard_prefilter"]


def reference_tf(design, form="eq2") -> TFSpec:
    """The band-pass + skyhook reference as one stable :class:`TFSpec`."""
    r = design.reference
    wl, wh = (2 * math.pi * f for f in r.bandpass_hz)
    wn, z = r.omega_n, r.zeta
    num = [[-wh], [1.0, 2 * z * wn]]
    den = [[1.0, wl], [1.0, wh], [1.0, 2 * z * wn, wn * wn]]
    if form == "eq18":            # Eq. 18: 1/(s + 2) instead of 1/s
        num = num + [[1.0, 0.0]]
        den = den + [[1.0, r.integrator_replacement]]
    elif form != "eq2":
        raise ValueError(f"reference form must be 'eq2' or 'eq18', got {form!r}")
    return TFSpec.from_coefficients(num, den)


def reference_block(design, h, form="eq2"):
    """Exact ZOH discretization of :func:`reference_tf` at step ``h``."""
    return discretize(realize(reference_tf(design, form)), h)


def guard_prefilter(G_m, zeros, h):
    """ZOH of the prefilter ``F = B_m' B_m(0) / (B_m B_m'(0))`` that moves G_m's zeros to ``zeros``.

    Under MRAC on the identified plant ``x_r = G_m r_in`` (Sec. 4), and the zeros of ``G_m`` enter
    only the feed-forward ``T = B_m / b`` of the RST (``A R + B S = A_m A_o`` holds the poles only), so
    ``F x_ref`` in place of ``x_ref`` gives ``x_r = G_m' x_ref`` with

        G_m' = G_m F = B_m' A_m^{-1} B_m(0) / B_m'(0),

    the same poles, loop and DC gain, other zeros. ``F``'s poles are G_m's zeros, so they must be
    real and negative (stable), and ``zeros`` as many (``F`` biproper). ``zeros``: rad/s, negative.

    Raises
    ------
    DesignError
        at ``supervisor.guard_zeros`` when G_m's zeros do not allow the prefilter.
    """
    check_guard_zeros(G_m, zeros)
    old, new = [complex(z) for z in G_m.zeros], [float(z) for z in zeros]
    gain = float(np.prod([-z.real for z in old]) / np.prod([-z for z in new]))      # F(0) = 1
    return discretize(realize(TFSpec(tuple(complex(z) for z in new), tuple(old), gain)), h)
