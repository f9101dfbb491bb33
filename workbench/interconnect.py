"""The H∞ open-loop interconnection of the paper's Fig. 7(b).

Reconstructed in NOTES.md §2 (the figure did not survive extraction):

====================  ======================================  ===========
signal                meaning                                 equation
====================  ======================================  ===========
``u_p = u + w``       plant input with input-multiplicative   ``z = W_Δ u``
                      uncertainty
``x_r``               ``G_nom u_p + W_d2 d2``                 Eqs. 17, 11
``zdd``               ``W_d3 d3`` (base acceleration)         Eq. 12
``x_ref``             ``G_ref zdd``                           Eq. 18
``e1``                ``W_u u``                               Eq. 14
``e2``                ``W_p (x_ref − x_r)``                   Eq. 15
``y1``                ``x_r + W_d1 d1`` (LVDT)                Eq. 10
``y2``                ``zdd + W_d4 d4`` (accelerometer)       Eq. 13
====================  ======================================  ===========

Inputs ``[w, d1, d2, d3, d4, u]``, outputs ``[z, e1, e2, y1, y2]``; the
last two outputs are measurements and the last input is the control
(python-control's convention for :func:`control.hinfsyn`).
"""

from __future__ import annotations

import control
import numpy as np

from .design import Design
from .lti import TFSpec, realize

__all__ = ["generalized_plant", "INPUTS", "OUTPUTS", "NMEAS", "NCON",
           "UNCERTAINTY_ROWS", "UNCERTAINTY_COLS", "PERFORMANCE_ROWS", "PERFORMANCE_COLS"]

INPUTS = ("w", "d1", "d2", "d3", "d4", "u")
OUTPUTS = ("z", "e1", "e2", "y1", "y2")
NMEAS = 2   # y1 (LVDT, x - z), y2 (accelerometer, z'')
NCON = 1    # u (valve voltage)
# channel indices of the closed loop N = F_l(P, K) (3 x 5) for μ analysis
UNCERTAINTY_ROWS, UNCERTAINTY_COLS = (0,), (0,)
PERFORMANCE_ROWS, PERFORMANCE_COLS = (1, 2), (1, 2, 3, 4)


def _block(spec: TFSpec, name: str, inp: str, out: str) -> control.StateSpace:
    return realize(spec, name=name, inputs=[inp], outputs=[out])


def generalized_plant(design: Design, *, reference_form: str | None = None) -> control.StateSpace:
    """Build P of Fig. 7(b) from a design.

    Each block is realized on its own as a cascade of balanced sections
    (:func:`workbench.lti.realize`) and the blocks are then connected, so
    that no high-order polynomial is ever formed (NOTES.md §3).

    Parameters
    ----------
    design : Design
        A validated design (:func:`workbench.design.load`).
    reference_form : {"eq18", "eq2"}, optional
        Skyhook reference used in ``e2``; defaults to
        ``design.reference.synthesis_form`` (the paper uses Eq. 18).

    Returns
    -------
    control.StateSpace
        Named inputs ``w, d1, d2, d3, d4, u`` and outputs
        ``z, e1, e2, y1, y2``; ``nmeas = 2``, ``ncon = 1``.
    """
    W = design.weights
    form = reference_form or design.reference.synthesis_form
    G_ref = design.reference.G_ref_eq18 if form == "eq18" else design.reference.G_ref_eq2
    blocks = [
        _block(W.W_Delta, "W_Delta", "u", "z"),                  # Eq. 16
        _block(design.plant.G_nom, "G_nom", "u_p", "x_nom"),     # Eq. 17
        _block(W.W_d2, "W_d2", "d2", "bearing"),                 # Eq. 11
        _block(W.W_d3, "W_d3", "d3", "zdd"),                     # Eq. 12
        _block(G_ref, "G_ref", "zdd", "x_ref"),                  # Eq. 18 (or Eq. 2)
        _block(W.W_u, "W_u", "u", "e1"),                         # Eq. 14
        _block(W.W_p, "W_p", "track_err", "e2"),                 # Eq. 15
        _block(W.W_d1, "W_d1", "d1", "lvdt_noise"),              # Eq. 10
        _block(W.W_d4, "W_d4", "d4", "acc_noise"),               # Eq. 13
        control.summing_junction(["u", "w"], "u_p", name="sum_up"),
        control.summing_junction(["x_nom", "bearing"], "x_r", name="sum_xr"),
        control.summing_junction(["x_ref", "-x_r"], "track_err", name="sum_err"),
        control.summing_junction(["x_r", "lvdt_noise"], "y1", name="sum_y1"),
        control.summing_junction(["zdd", "acc_noise"], "y2", name="sum_y2"),
    ]
    P = control.interconnect(blocks, inplist=list(INPUTS), outlist=list(OUTPUTS),
                             inputs=list(INPUTS), outputs=list(OUTPUTS), name="P")
    # interconnect returns a StateSpace with named signals; make sure it is
    # a plain LTI StateSpace (not a nonlinear I/O system).
    P = control.ss(np.asarray(P.A), np.asarray(P.B), np.asarray(P.C), np.asarray(P.D),
                   inputs=list(INPUTS), outputs=list(OUTPUTS), name="P")
    return P
