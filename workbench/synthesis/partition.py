"""The generalized plant split into the blocks of the standard H∞ problem.

``P = [[A, B1, B2], [C1, D11, D12], [C2, D21, D22]]``: the last ``nmeas`` outputs are the
measurements y, the last ``ncon`` inputs the controls u (python-control's convention).
:func:`partition_plant` validates P once, for every route; the transforms below change the
realization or the units of the problem but not the controllers that solve it.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import control
import numpy as np

from workbench.errors import SystemShapeError
from workbench.lti.norms import ss_data

__all__ = ["PartitionedPlant", "partition_plant", "state_transformed", "gamma_normalized"]


@dataclass
class PartitionedPlant:
    """The blocks of a generalized plant (see the module docstring)."""

    A: np.ndarray
    B1: np.ndarray
    B2: np.ndarray
    C1: np.ndarray
    C2: np.ndarray
    D11: np.ndarray
    D12: np.ndarray
    D21: np.ndarray
    D22: np.ndarray

    @property
    def dims(self):
        """``(n, nw, nu, nz, ny)``: states, disturbances, controls, performance outputs, measurements."""
        return (self.A.shape[0], self.B1.shape[1], self.B2.shape[1], self.C1.shape[0], self.C2.shape[0])

    def ss(self):
        """The plant as one ``control.StateSpace``."""
        B = np.hstack([self.B1, self.B2])
        C = np.vstack([self.C1, self.C2])
        D = np.block([[self.D11, self.D12], [self.D21, self.D22]])
        return control.ss(self.A, B, C, D)

    def without_d22(self) -> "PartitionedPlant":
        """The plant with ``D22 = 0``: the routes design for it and shift the loop back
        (:func:`workbench.synthesis.precondition.d22_shift`)."""
        return dataclasses.replace(self, D22=np.zeros_like(self.D22))


def state_transformed(pl: PartitionedPlant, T, Ti) -> PartitionedPlant:
    """The plant in the state basis ``x = T x~`` (``Ti = T^-1``); the I/O map,
    hence any controller designed for it, is unchanged."""
    return PartitionedPlant(Ti @ pl.A @ T, Ti @ pl.B1, Ti @ pl.B2, pl.C1 @ T, pl.C2 @ T, pl.D11, pl.D12,
                            pl.D21, pl.D22)


def gamma_normalized(pl: PartitionedPlant, c) -> PartitionedPlant:
    """z <- z/sqrt(c), w <- w/sqrt(c): the closed-loop norm of any controller
    is divided by c exactly (so that gamma ~ 1 in the solved problem)."""
    sc = 1.0 / np.sqrt(c)
    return PartitionedPlant(pl.A, pl.B1 * sc, pl.B2, pl.C1 * sc, pl.C2, pl.D11 / c, pl.D12 * sc, pl.D21 * sc,
                            pl.D22)


def partition_plant(P, nmeas, ncon) -> PartitionedPlant:
    """Validate P and split it into the blocks of the standard problem.

    Raises
    ------
    SystemShapeError
        P not a continuous ``control.StateSpace``, non-finite entries, or
        ``nmeas``/``ncon`` inconsistent with the size of P.
    """
    if not isinstance(P, control.StateSpace):
        raise SystemShapeError(
            f"P must be a control.StateSpace (generalized plant), got {type(P).__name__}; "
            "convert transfer functions with control.ss first")
    if P.dt not in (0, None):
        raise SystemShapeError(f"P must be continuous-time (dt=0), got dt={P.dt}; "
                               "synthesize in continuous time and use reduce.discretize_controller")
    if isinstance(nmeas, bool) or isinstance(ncon, bool) or int(nmeas) != nmeas or int(ncon) != ncon:
        raise SystemShapeError(f"nmeas and ncon must be integers, got {nmeas!r}, {ncon!r}")
    nmeas, ncon = int(nmeas), int(ncon)
    if nmeas < 1 or nmeas >= P.noutputs:
        raise SystemShapeError(
            f"nmeas={nmeas} is inconsistent with P: P has {P.noutputs} outputs, and nmeas must be in "
            f"1..{P.noutputs - 1} (the last nmeas outputs are measurements, at least one output is z)")
    if ncon < 1 or ncon >= P.ninputs:
        raise SystemShapeError(
            f"ncon={ncon} is inconsistent with P: P has {P.ninputs} inputs, and ncon must be in "
            f"1..{P.ninputs - 1} (the last ncon inputs are controls, at least one input is w)")
    A, B, C, D = ss_data(P)
    for name, M in (("A", A), ("B", B), ("C", C), ("D", D)):
        if not np.all(np.isfinite(M)):
            raise SystemShapeError(f"P.{name} has non-finite entries (nan/inf)")
    if A.shape[0] == 0:
        raise SystemShapeError("P.A is empty: a static generalized plant needs no dynamic H-infinity synthesis")
    nw, nz = P.ninputs - ncon, P.noutputs - nmeas
    return PartitionedPlant(A, B[:, :nw].copy(), B[:, nw:].copy(), C[:nz].copy(), C[nz:].copy(),
                            D[:nz, :nw].copy(), D[:nz, nw:].copy(), D[nz:, :nw].copy(), D[nz:, nw:].copy())
