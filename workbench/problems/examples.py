"""Textbook robust-control problems used as peer checks and benchmarks."""

from __future__ import annotations

import control
import numpy as np
import scipy.linalg

__all__ = ["skogestad_p325"]


def skogestad_p325():
    """Distillation column robust-performance problem, Skogestad &
    Postlethwaite (2006), Table 8.1 / p. 325 (the same interconnection as
    dkpy's ``example_skogestad2006_p325``).

    Returns
    -------
    P : control.StateSpace
        Inputs ``[w_del (2), w (2), u (2)]``, outputs ``[z_del (2), z_p (2), y (2)]``;
        structure ``[(1, 1), (1, 1), (2, 2)]`` (two input-uncertainty scalars, the
        2×2 performance block); ``nmeas = ncon = 2``.
    K : control.StateSpace
        The book's inverse-based controller ``0.7 (75 s + 1)/s · G0⁻¹``
        (μ_RP ≈ 5.77).
    """
    G0 = np.array([[87.8, -86.4], [108.2, -109.6]])
    lag = control.tf([1], [75, 1])
    G = control.append(lag, lag) * control.tf(G0.reshape(2, 2, 1), np.ones((2, 2, 1)))
    wp = control.tf([10, 1], [10, 1e-5])
    Wp = 0.5 * control.append(wp, wp)
    wi = control.tf([1, 0.2], [0.5, 1])
    Wi = control.append(wi, wi)
    G.name, Wp.name, Wi.name = "G", "Wp", "Wi"
    sum_w = control.summing_junction(inputs=["u_w", "u_G"], dimension=2, name="sum_w")
    sum_del = control.summing_junction(inputs=["u_del", "u_u"], dimension=2, name="sum_del")
    split = control.summing_junction(inputs=["u"], dimension=2, name="split")
    P = control.interconnect(
        syslist=[G, Wp, Wi, sum_w, sum_del, split],
        connections=[["G.u", "sum_del.y"], ["sum_del.u_u", "split.y"], ["sum_w.u_G", "G.y"],
                     ["Wp.u", "sum_w.y"], ["Wi.u", "split.y"]],
        inplist=["sum_del.u_del", "sum_w.u_w", "split.u"], outlist=["Wi.y", "Wp.y", "-sum_w.y"])
    ki = control.tf([75, 1], [1, 1e-5])
    K = 0.7 * control.append(ki, ki) * control.tf(scipy.linalg.inv(G0).reshape(2, 2, 1), np.ones((2, 2, 1)))
    return control.ss(P), control.ss(K)
