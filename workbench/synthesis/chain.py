r"""The synthesis as a chain of plant transformations, each with its inverse, and the record of one attempt.

Before a solver sees the generalized plant, the LMI route transforms it in three steps, none of
which changes the closed-loop norm any controller achieves (up to the known factor of the γ
normalization):

1. :class:`D22Shift` - design for ``D22 = 0``; the controller for P is
   ``K = K_0 (I + D_{22} K_0)^{-1}`` (:func:`workbench.synthesis.precondition.d22_shift`);
2. :class:`Preconditioning` - frequency scale ``s \to \omega_0 s``, a state basis (the
   *realization*: balanced, sectioned, scaled or original) and unit-norm u / y channels
   (:func:`workbench.synthesis.precondition.precondition_plant`); undone in the controller by
   :func:`workbench.synthesis.precondition.unscale_controller`;
3. :class:`GammaNormalization` - ``z \to z/\sqrt c``, ``w \to w/\sqrt c``, which divides every
   closed-loop norm by c exactly (:func:`workbench.synthesis.partition.gamma_normalized`);
   its inverse multiplies the levels by c and leaves the controller as it is.

Each step's ``apply`` returns the transformed plant together with the step itself, which holds
the data its ``invert`` needs (the scalings, the D22 block, c): the shape of a reduction chain
in a modelling language (apply forward, keep the inverse data, invert the solution backward).
:class:`SynthesisChain` composes the three; :class:`Attempt` is the typed record of one solve
of one formulation on one link of the chain, serialized into ``solver_stats["attempts"]``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import control
import numpy as np

from workbench.synthesis.partition import PartitionedPlant, gamma_normalized
from workbench.synthesis.precondition import d22_shift, precondition_plant, unscale_controller

__all__ = ["D22Shift", "Preconditioning", "GammaNormalization", "SynthesisChain", "LmiSolution", "Attempt"]


@dataclass(frozen=True)
class D22Shift:
    """Step 1: the plant with ``D22 = 0``; its inverse the loop shift ``u = K_0 (y - D_{22} u)``.

    Attributes
    ----------
    D22 : numpy.ndarray
        The plant's own D22 (the step is the identity when it is zero).
    """

    D22: np.ndarray

    @classmethod
    def apply(cls, pl: PartitionedPlant) -> tuple:
        """``(plant with D22 = 0, the step)``."""
        return pl.without_d22(), cls(pl.D22)

    @property
    def active(self) -> bool:
        """True when the plant had a nonzero D22 (the shift changes the controller)."""
        return bool(np.any(self.D22 != 0))

    def invert(self, K0):
        """The controller for the plant with D22 from ``K0`` designed for ``D22 = 0``."""
        return d22_shift(K0, self.D22) if self.active else K0


@dataclass(frozen=True)
class Preconditioning:
    """Step 2: frequency scaling, realization (state basis) and u / y scaling.

    Attributes
    ----------
    info : dict
        What was done (``omega0``, ``realization`` actually used, the u / y scalings, the
        condition number of the state transform), as
        :func:`workbench.synthesis.precondition.precondition_plant` reports it.
    Su, Sy : numpy.ndarray
        ``u = Su u~``, ``y~ = Sy y``.
    """

    info: dict
    Su: np.ndarray
    Sy: np.ndarray

    @classmethod
    def apply(cls, pl0: PartitionedPlant, realization: str, omega0) -> tuple:
        """``(preconditioned plant, the step)`` (``pl0`` with ``D22 = 0``)."""
        pl_s, info, Su, Sy = precondition_plant(pl0, realization, omega0)
        return pl_s, cls(info, Su, Sy)

    @property
    def key(self) -> tuple:
        """``(realization used, omega0)``: the coordinates, which a Riccati bisection depends on."""
        return (self.info["realization"], self.info["omega0"])

    def invert(self, Ak, Bk, Ck, Dk):
        """``K(s) = Su K~(s/w0) Sy`` as a ``control.StateSpace``; None if an entry is not finite."""
        Ak, Bk, Ck, Dk = unscale_controller(Ak, Bk, Ck, Dk, self.info["omega0"], self.Su, self.Sy)
        if not all(np.all(np.isfinite(M)) for M in (Ak, Bk, Ck, Dk)):
            return None
        return control.ss(Ak, Bk, Ck, Dk)


@dataclass(frozen=True)
class GammaNormalization:
    """Step 3: ``z, w`` scaled by ``1/sqrt(c)``, so that the solved problem has γ near 1.

    Attributes
    ----------
    c : float
        The factor every closed-loop norm is divided by (1: the identity).
    """

    c: float = 1.0

    def apply(self, pl: PartitionedPlant) -> PartitionedPlant:
        """The normalized plant (:func:`workbench.synthesis.partition.gamma_normalized`)."""
        return gamma_normalized(pl, self.c)

    def invert_level(self, gamma: float) -> float:
        """A level of the normalized problem as a level of the original one (``c gamma``)."""
        return gamma * self.c


@dataclass(frozen=True)
class SynthesisChain:
    """The three steps in the order they are applied to P (and inverted on the controller)."""

    d22: D22Shift
    preconditioning: Preconditioning
    normalization: GammaNormalization = field(default_factory=GammaNormalization)

    def normalized(self, c: float) -> "SynthesisChain":
        """The same chain with γ normalization ``c``."""
        return SynthesisChain(self.d22, self.preconditioning, GammaNormalization(c))

    def controller(self, Ak, Bk, Ck, Dk):
        """The controller for P from one of the solved plant: the inverses in reverse order
        (the γ normalization leaves the controller as it is); None if not finite."""
        K0 = self.preconditioning.invert(Ak, Bk, Ck, Dk)
        return None if K0 is None else self.d22.invert(K0)

    def info(self) -> dict:
        """The ``preconditioning`` record of a result: the step-2 info, the γ normalization, and
        ``d22_loop_shift`` when step 1 changed the controller."""
        out = dict(self.preconditioning.info, gamma_normalization=self.normalization.c)
        if self.d22.active:
            out["d22_loop_shift"] = True
        return out


@dataclass(frozen=True)
class LmiSolution:
    """What an LMI formulation's stages found on the solved (normalized) plant.

    Attributes
    ----------
    variables : tuple
        ``(X, Y, Ah, Bh, Ch, Dh)`` of the SGC LMI, for
        :func:`workbench.synthesis.lmi_sgc.reconstruct`.
    gamma_solver_min : float
        The stage-1 minimum (or the Riccati level stage 2 was started at).
    gamma_lmi : float
        The level the controller is certified at (stage 2).
    plant : PartitionedPlant or None
        The plant in the state basis the variables are in, when it is not the solved plant
        (the reduced LMIs solve in a lifted basis); None: the solved plant.
    """

    variables: tuple
    gamma_solver_min: float
    gamma_lmi: float
    plant: Any = None


#: Attempt fields written only when set (None: the attempt did not get that far)
_OPTIONAL = ("gamma_normalization", "cvxpy_status", "riccati_start", "gamma_solver_min", "verified", "gamma",
             "regularized_scan", "central_levels", "escalated_bound", "conditioning")
#: the serialized names that differ from the field names: ``gamma_opt`` is the key report.json
#: has always used for the solver's stage-1 minimum (kept so that existing reports compare)
_KEYS = {"gamma_solver_min": "gamma_opt"}


@dataclass(frozen=True)
class Attempt:
    """One solve of one formulation on one realization (and γ normalization), as recorded.

    Attributes
    ----------
    realization : str
        The state basis used (:class:`Preconditioning`), or ``"balanced"`` for the
        regularized route.
    formulation : str
        ``"reduced"``, ``"projected"``, ``"sgc"``, ``"regularized"``, ``"central"`` or
        ``"central_regularized"`` (:mod:`workbench.synthesis.central_regularized`).
    status : str
        A status of :mod:`workbench.errors`.
    error : str or None
        Why it failed (None when it did not).
    gamma_normalization : float, optional
        The ``c`` of :class:`GammaNormalization`.
    cvxpy_status : dict, optional
        The solver's status of each stage.
    riccati_start : float, optional
        The Riccati bisection's feasible level the stage 2 was solved at (no stage 1).
    gamma_solver_min : float, optional
        The solver's stage-1 minimum (serialized as ``gamma_opt``).
    verified : bool, optional
        Whether its controller passed the independent verification.
    gamma : float, optional
        Its controller's recomputed closed-loop norm.
    regularized_scan, central_levels : list, optional
        The levels the regularized / central routes tried.
    escalated_bound : float, optional
        The looser compactness bound of a re-solve (:data:`workbench.synthesis.strategy.ESCALATED_BOUNDS`).
    conditioning : bool, optional
        True for the SGC re-solve of a controller stiffer than the trusted pole bound.
    """

    realization: str
    formulation: str
    status: str
    error: Any = None
    gamma_normalization: Any = None
    cvxpy_status: Any = None
    riccati_start: Any = None
    gamma_solver_min: Any = None
    verified: Any = None
    gamma: Any = None
    regularized_scan: Any = None
    central_levels: Any = None
    escalated_bound: Any = None
    conditioning: Any = None

    def to_dict(self) -> dict:
        """The record as ``solver_stats["attempts"]`` holds it (unset optional fields left out,
        except ``gamma`` once the attempt was judged: it is None when no controller came)."""
        out = {"realization": self.realization, "formulation": self.formulation, "status": self.status,
               "error": self.error}
        for name in _OPTIONAL:
            value = getattr(self, name)
            if value is not None or (name == "gamma" and self.verified is not None):
                out[_KEYS.get(name, name)] = value
        return out

    @classmethod
    def from_dict(cls, d: dict) -> "Attempt":
        """The record of a dict of :meth:`to_dict`."""
        names = {_KEYS.get(n, n): n for n in ("realization", "formulation", "status", "error") + _OPTIONAL}
        return cls(**{names[k]: v for k, v in d.items() if k in names})
