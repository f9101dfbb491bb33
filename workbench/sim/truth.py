"""Truth plants beyond the model: realization and batching.

A scenario's :class:`~workbench.design.scenarios.TruthSpec` makes the simulated
plant ``G_p(s) T(s)``: the model of Eq. 7 driven by the valve voltage through
``T``, the product of the truth plant's LTI components. Since the loop is SISO
this is ``G_p (1 + W_Delta Delta)`` with ``Delta = (T - 1) / W_Delta``, the
input-multiplicative uncertainty the H-infinity controller was designed for
(Eq. 16). ``T`` is put on the input side so that the model's phase-variable
states ``[x_r, x_r', x_r'']`` keep their meaning (the relative position and the
relative acceleration stay states, read by :func:`~workbench.sim.step.loop_step`
as before): the plant state becomes ``[x_p; x_T]`` with

    x_p' = A_p x_p + B_p (C_T x_T + D_T u),   x_T' = A_T x_T + B_T u,

discretized exactly (ZOH) like the model plant alone (the valve voltage is
held over a step, so the ZOH of the augmented state is exact for any speed of
``T``'s poles). Sensor quantization (not LTI) rounds the LVDT / accelerometer
samples inside the loop step.

A batch of scenarios shares one loop structure: every row's ``T`` is padded
with inert states to the largest order of the batch. When no row has a truth
plant (or every one is of size zero), there is no augmentation at all and the
run is the model plant's, bit for bit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import control
import numpy as np

from workbench.design.scenarios import TruthComponent, TruthSpec
from workbench.errors import ScenarioError
from workbench.lti.freq import frequency_response
from workbench.lti.norms import hinf_norm
from workbench.lti.realize import TFSpec, realize

__all__ = ["component_system", "truth_system", "delta_system", "random_delta", "delta_norm",
           "BatchTruth", "batch_truth", "describe", "explicit_truth"]


def _ss(A, B, C, D) -> control.StateSpace:
    A = np.atleast_2d(np.asarray(A, float)) if np.size(A) else np.zeros((0, 0))
    n = A.shape[0]
    B = np.asarray(B, float).reshape(n, 1) if n else np.zeros((0, 1))
    C = np.asarray(C, float).reshape(1, n) if n else np.zeros((1, 0))
    return control.ss(A, B, C, np.asarray(D, float).reshape(1, 1))


def _second_order(w, zeta, c_gain=1.0, d=0.0) -> control.StateSpace:
    """``d + c_gain w^2 / (s^2 + 2 zeta w s + w^2)`` in the scaled states ``(y, y'/w)``
    (entries O(w), not O(w^2))."""
    return _ss([[0.0, w], [-w, -2.0 * zeta * w]], [[0.0], [w]], [[c_gain, 0.0]], [[d]])


def random_delta(order: int, seed: int, band_hz=(1.0, 500.0), delta_scale: float = 1.0) -> control.StateSpace:
    """A seeded random stable real-rational ``Delta(s)`` with ``||Delta||_inf = delta_scale``.

    Poles: ``order`` of them, a random number of lightly to well damped pairs
    (damping uniform in [0.05, 1]) and real poles, natural frequencies
    log-uniform in ``2 pi band_hz``; zeros: a random number (0..order), with
    real parts of either sign (non-minimum phase allowed), frequencies from the
    same law; a random sign. The gain is set from the certified H-infinity norm
    (:func:`workbench.lti.norms.hinf_norm`)."""
    rng = np.random.default_rng(int(seed))
    lo, hi = (math.log(2 * math.pi * f) for f in band_hz)

    def roots(n, stable):
        out = []
        m = int(rng.integers(0, n // 2 + 1))
        for _ in range(m):
            w = math.exp(rng.uniform(lo, hi))
            z = rng.uniform(0.05, 1.0) if stable else rng.uniform(-1.0, 1.0)
            re, im = -z * w, w * math.sqrt(max(1.0 - z * z, 0.0))
            out += [complex(re, im), complex(re, -im)]
        for _ in range(n - 2 * m):
            w = math.exp(rng.uniform(lo, hi))
            out.append(complex(-w if stable else rng.choice([-1.0, 1.0]) * w, 0.0))
        return tuple(out)

    poles = roots(int(order), True)
    zeros = roots(int(rng.integers(0, order + 1)), False)
    sign = float(rng.choice([-1.0, 1.0]))
    D0 = realize(TFSpec(zeros, poles, sign))
    nrm = hinf_norm(D0).value
    if not (np.isfinite(nrm) and nrm > 0):  # pragma: no cover - a stable nonzero draw always has a norm
        raise ScenarioError(f"random Delta (order {order}, seed {seed}) has norm {nrm}")
    k = float(delta_scale) / nrm
    return control.ss(D0.A, D0.B, D0.C * k, D0.D * k)


def _plus_weighted(delta: control.StateSpace, design) -> control.StateSpace:
    """``1 + W_Delta Delta`` (Eq. 16)."""
    W = realize(design.weights.W_Delta)
    T = control.series(delta, W)
    return control.ss(T.A, T.B, T.C, np.asarray(T.D) + 1.0)


def component_system(c: TruthComponent, design) -> control.StateSpace:
    """``T_i(s)`` of one LTI component (SISO, stable)."""
    if c.kind == "random":
        return _plus_weighted(random_delta(c.order, c.seed, c.band_hz, c.delta_scale), design)
    if c.kind == "delta":
        return _plus_weighted(_ss(c.A, c.B, c.C, c.D), design)
    if c.kind == "valve":
        return _second_order(2 * math.pi * c.bandwidth_hz, c.damping)
    if c.kind == "mode":
        return _second_order(2 * math.pi * c.frequency_hz, c.damping, c.gain, 1.0 - c.gain)
    if c.kind == "delay":
        if c.delay_s == 0:
            return _ss([], [], [], [[1.0]])
        num, den = control.pade(c.delay_s, c.pade_order)
        return realize(TFSpec.from_coefficients(list(num), list(den)))
    raise ScenarioError(f"truth component kind {c.kind!r} is not LTI")


def _nontrivial(c: TruthComponent) -> bool:
    return not TruthSpec((c,)).trivial


def truth_system(truth: TruthSpec, design) -> control.StateSpace:
    """``T(s)``: the product of the truth plant's LTI components (static 1 if none)."""
    return _truth_cached(truth, design.weights.W_Delta)


class _Weights:
    """The one part of a design the components need (hashable, for the cache)."""

    def __init__(self, W_Delta):
        self.W_Delta = W_Delta


class _DesignView:
    def __init__(self, W_Delta):
        self.weights = _Weights(W_Delta)


# a batch realizes each row's T(s) for the loop, the metrics and the norm: realizing (and the
# certified norm of a random Delta) costs ~0.1 s, so each (spec, W_Delta) is realized once
@lru_cache(maxsize=256)
def _truth_cached(truth: TruthSpec, W_Delta) -> control.StateSpace:
    view = _DesignView(W_Delta)
    T = _ss([], [], [], [[1.0]])
    for c in truth.lti:
        if _nontrivial(c):
            T = control.series(T, component_system(c, view))
    return T


def delta_system(truth: TruthSpec, design) -> control.StateSpace:
    """``Delta = (T - 1) / W_Delta``: the truth plant as the design's uncertainty (Eq. 16)."""
    T = truth_system(truth, design)
    W = design.weights.W_Delta
    Winv = realize(TFSpec(tuple(W.poles), tuple(W.zeros), 1.0 / W.gain))
    Tm1 = control.ss(T.A, T.B, T.C, np.asarray(T.D) - 1.0)
    return control.series(Tm1, Winv)


def delta_norm(truth: TruthSpec, design) -> dict:
    """``||Delta||_inf`` of the truth plant and where it peaks (rad/s), by the
    Hamiltonian test (:func:`workbench.lti.norms.hinf_norm`)."""
    return dict(_norm_cached(truth, design.weights.W_Delta))


@lru_cache(maxsize=256)
def _norm_cached(truth: TruthSpec, W_Delta) -> tuple:
    D = delta_system(truth, _DesignView(W_Delta))
    if D.nstates == 0:
        return (("delta_hinf_norm", float(abs(np.asarray(D.D)[0, 0]))), ("delta_peak_rad_s", 0.0))
    r = hinf_norm(D)
    return (("delta_hinf_norm", float(r.value)), ("delta_peak_rad_s", float(r.peak_omega)))


def explicit_truth(delta: control.StateSpace, name: str = "delta") -> TruthSpec:
    """A truth plant ``G_p (1 + W_Delta Delta)`` for a given stable SISO ``Delta(s)``."""
    A, B, C, D = (np.asarray(x, float) for x in (delta.A, delta.B, delta.C, delta.D))
    tup = lambda M: tuple(tuple(float(v) for v in r) for r in np.atleast_2d(M)) if M.size else ()  # noqa: E731
    return TruthSpec((TruthComponent(kind="delta", A=tup(A), B=tup(B), C=tup(C), D=tup(D)),), name=name)


def describe(truth: TruthSpec | None, design) -> dict:
    """What ``metrics.json["truth_plant"]`` records: the components, the
    resulting ``||Delta||_inf`` and the quantization steps; ``{"kind": "model"}``
    when the model plant ran."""
    if truth is None or truth.trivial:
        return {"kind": "model"}
    out = dict(truth.describe(), kind="truth")
    out["order"] = int(truth_system(truth, design).nstates)
    out.update(delta_norm(truth, design))
    out["lvdt_lsb_m"], out["accel_lsb_m_s2"] = truth.lvdt_lsb_m, truth.accel_lsb_m_s2
    return out


@dataclass(frozen=True)
class BatchTruth:
    """The truth plants of a batch, padded to one order ``n``.

    ``AT (B, n, n)``, ``BT (B, n, 1)``, ``CT (B, 1, n)``, ``DT (B,)``; ``q1``,
    ``q2`` (B,) the LVDT / accelerometer quantization steps (0: none) and
    ``quantized`` whether any row quantizes."""

    n: int
    AT: np.ndarray
    BT: np.ndarray
    CT: np.ndarray
    DT: np.ndarray
    q1: np.ndarray
    q2: np.ndarray

    @property
    def quantized(self) -> bool:
        return bool(np.any(self.q1 > 0) or np.any(self.q2 > 0))

    def trace_identity(self):
        """What the traced loop step reads of the batch's truth plants (the loop fingerprint's
        :mod:`workbench.sim.fingerprint`): the padded order and whether any row quantizes (the
        quantization steps are the loop's own constants); each row's matrices enter the step
        as per-chunk parameters only (``plant_discrete``, ``model_outputs``)."""
        return ("BatchTruth", int(self.n), self.quantized)

    def take(self, rows) -> "BatchTruth":
        """The truth plants of the batch's ``rows`` (same padded order)."""
        rows = np.asarray(rows, int)
        return BatchTruth(self.n, self.AT[rows], self.BT[rows], self.CT[rows], self.DT[rows], self.q1[rows],
                          self.q2[rows])

    def augment(self, As, Bs):
        """Continuous ``(A, B)`` of ``[x_p; x_T]`` from the model's batched ``As (B, n_p, n_p)``,
        ``Bs (B, n_p, 1)`` (``n_p`` the model plant's order)."""
        nb, n, k = As.shape[0], self.n, As.shape[-1]
        A = np.zeros((nb, k + n, k + n))
        A[:, :k, :k] = As
        A[:, :k, k:] = Bs @ self.CT
        A[:, k:, k:] = self.AT
        B = np.zeros((nb, k + n, 1))
        B[:, :k, :] = Bs * self.DT[:, None, None]
        B[:, k:, :] = self.BT
        return A, B


def batch_truth(truths, design) -> BatchTruth | None:
    """The :class:`BatchTruth` of a batch's truth specs (``None`` entries: the model
    plant), or ``None`` when no row has a truth plant beyond the model."""
    truths = list(truths)
    if all(t is None or t.trivial for t in truths):
        return None
    systems = [None if (t is None or t.trivial) else truth_system(t, design) for t in truths]
    n = max([s.nstates for s in systems if s is not None], default=0)
    nb = len(truths)
    AT, BT, CT = np.zeros((nb, n, n)), np.zeros((nb, n, 1)), np.zeros((nb, 1, n))
    DT = np.ones(nb)
    for b, s in enumerate(systems):
        if s is None:
            continue
        k = s.nstates
        AT[b, :k, :k], BT[b, :k], CT[b, :, :k] = s.A, s.B, s.C
        DT[b] = float(np.asarray(s.D)[0, 0])
        if k and not np.all(np.linalg.eigvals(np.asarray(s.A)).real < 0):
            raise ScenarioError(f"the truth plant of batch row {b} is not stable: T(s) has a pole in Re s >= 0")
    q1 = np.array([0.0 if t is None else t.lvdt_lsb_m for t in truths])
    q2 = np.array([0.0 if t is None else t.accel_lsb_m_s2 for t in truths])
    return BatchTruth(n, AT, BT, CT, DT, q1, q2)


def truth_response(truth: TruthSpec, design, omega) -> np.ndarray:
    """``T(j omega)`` (for tests and plots)."""
    return frequency_response(truth_system(truth, design), np.asarray(omega, float))[:, 0, 0]
