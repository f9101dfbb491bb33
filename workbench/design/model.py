"""Design files: load a TOML design once, validate everything, freeze it.

:func:`load` reads ``designs/NAME.toml`` and returns a :class:`Design`, a
tree of frozen dataclasses. Validation happens here and only here; every
error is a :class:`~workbench.errors.DesignError` naming the key path
(``weights.W_p.den``) and what was expected. Unknown keys are errors.

Transfer functions are written either as coefficients
``{num = [...], den = [...], gain = k}`` (each of ``num``/``den`` a flat
coefficient list, highest power first, or a list of factor polynomials) or
as roots ``{zeros = [...], poles = [...], gain = k}`` where a complex pair is
written ``[re, im]`` meaning ``re ± j im``. A bare number is a static gain.
"""

from __future__ import annotations

import math
import re
import tomllib
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from workbench.design import scenarios as scenario_spec
from workbench.design.linear_scenarios import parse_linear_scenarios
from workbench.design.plant_model import PlantModel, parse_plant_model
from workbench.design.reference_model import check_guard_zeros, check_reference_model
from workbench.design.schema import join, number, plant_zeros, string, table, tf_spec
from workbench.design.signal_graph import check_general
from workbench.design.supervisor import SupervisorSpec, parse_supervisor
from workbench.design.systems import (GeneralSpec, parse_parameters, parse_problem, parse_sums, parse_systems,
                                      parse_uncertainties)
from workbench.design.template import expand_template
from workbench.design.tuning import TuningSpec, parse_tuning
from workbench.errors import DesignError
from workbench.lti.realize import TFSpec

__all__ = [
    "Design", "PlantSpec", "ReferenceSpec", "MracSpec", "WeightsSpec", "SupervisorSpec",
    "BumplessSpec", "ImplementationSpec", "SynthesisSpec", "Requirement", "load", "loads",
    "from_dict", "design_hash", "REQUIREMENT_KEYS", "HYBRID_SECTIONS", "TEMPLATE_SECTIONS",
]


# ---------------------------------------------------------------------------
# frozen, typed objects
# ---------------------------------------------------------------------------
@dataclass(frozen=True)
class Meta:
    name: str
    title: str = ""
    source: str = ""


@dataclass(frozen=True)
class PlantSpec:
    """Actuator G_p(s) = b / (s (s² + a1 s + a2)) (Eq. 3 / Eq. 7), optionally with the servo
    valve's own pole: G_p(s) = b / (s (s² + a1 s + a2) (s/w_v + 1)), w_v = 2π valve_bandwidth_hz
    (the paper neglects it, Sec. 3; a fourth-order plant)."""

    a1: float
    a2: float
    b: float
    integrator_pole: float = 1e-5      # Eq. 17
    saturation_v: float = 5.0          # Sec. 5
    valve_rate_limit_v_per_s: float = math.inf
    valve_bandwidth_hz: float | None = None
    zeros: tuple = ()                  # the plant's zeros (rad/s, complex pairs both), b N(s), N(0) = 1
    # [plant.model]: any plant of the MRAC's class in physical parameters (design/plant_model.py);
    # then a1, a2 are NaN, b is B_p(0) at the nominal point, theta the physical parameters' nominal
    model: PlantModel | None = None

    @property
    def order(self) -> int:
        """n: 3, or 4 with the valve's pole (the model's order for a ``[plant.model]``)."""
        if self.model is not None:
            return self.model.order
        return 3 if self.valve_bandwidth_hz is None else 4

    @property
    def physical_names(self) -> tuple:
        """The names of the physical parameters (jumps, boxes, initial estimates are in these)."""
        return self.model.names if self.model is not None else ("a1", "a2", "b")

    def _model_tf(self, column):
        Ap, Bp, Bd = self.model.polynomials(self.model.nominal)
        return TFSpec.from_coefficients(Bp if column == 0 else Bd, Ap)

    @property
    def G_d(self) -> TFSpec | None:
        """``B_d / A_p``: the measured disturbance (base acceleration) to ``x_r`` (None: the
        paper's stiff actuator, which the base does not move)."""
        if self.model is None or not self.model.has_disturbance:
            return None
        return self._model_tf(1)

    @property
    def numerator(self) -> np.ndarray:
        """N(s) = prod (1 - s/z_i) (highest power first; N(0) = 1, so b stays the gain of Eq. 3)."""
        z = np.asarray(self.zeros, complex)
        return np.real(np.poly(z)) / np.real(np.prod(-z)) if z.size else np.array([1.0])

    @property
    def theta(self) -> np.ndarray:
        """θ = [a1, a2, b] (Sec. 4): the physical parameters (jumps, boxes and tuning ranges are in
        these; the MRAC estimates the coefficients of the plant's transfer function,
        :mod:`workbench.sim.plant`); a ``[plant.model]``'s physical parameters."""
        if self.model is not None:
            return self.model.nominal
        return np.array([self.a1, self.a2, self.b])

    def _valve(self):
        return [] if self.valve_bandwidth_hz is None else [[1.0 / (2 * math.pi * self.valve_bandwidth_hz), 1.0]]

    @property
    def G_p(self) -> TFSpec:
        """Eq. 3: b / (s (s² + a1 s + a2)), with the free integrator (and the valve's pole)."""
        if self.model is not None:
            return self._model_tf(0)
        return TFSpec.from_coefficients(self.b * self.numerator, [[1.0, 0.0], [1.0, self.a1, self.a2], *self._valve()])

    @property
    def G_nom(self) -> TFSpec:
        """Eq. 17: the integrator approximated by 1/(s + integrator_pole)."""
        if self.model is not None:
            if self.model.structure()[0]:
                raise ValueError("a [plant.model] with a free integrator has no G_nom yet")
            return self._model_tf(0)
        return TFSpec.from_coefficients(self.b * self.numerator, [[1.0, self.integrator_pole], [1.0, self.a1, self.a2],
                                                   *self._valve()])


@dataclass(frozen=True)
class ReferenceSpec:
    """Skyhook reference (Eq. 2, Eq. 18)."""

    omega_n: float
    zeta: float
    integrator_replacement: float = 2.0
    synthesis_form: str = "eq18"
    bandpass_hz: tuple = (0.2, 60.0)

    @property
    def G_ref_eq2(self) -> TFSpec:
        """Eq. 2: −(s + 2ζω_n) / (s (s² + 2ζω_n s + ω_n²))."""
        wn, z = self.omega_n, self.zeta
        return TFSpec.from_coefficients([-1.0, -2 * z * wn], [[1.0, 0.0], [1.0, 2 * z * wn, wn * wn]])

    @property
    def G_ref_eq18(self) -> TFSpec:
        """Eq. 18: −(s + 2ζω_n) / ((s + 2)(s² + 2ζω_n s + ω_n²))."""
        wn, z = self.omega_n, self.zeta
        return TFSpec.from_coefficients(
            [-1.0, -2 * z * wn], [[1.0, self.integrator_replacement], [1.0, 2 * z * wn, wn * wn]])

    @property
    def G_ref(self) -> TFSpec:
        """The form used for synthesis (``synthesis_form``)."""
        return self.G_ref_eq18 if self.synthesis_form == "eq18" else self.G_ref_eq2

    def theoretical_ratio(self, omega) -> np.ndarray:
        """Ideal skyhook acceleration ratio |ω_n² / (ω_n² − ω² + 2jζω_nω)|
        ("Theoretical II", NOTES.md §4)."""
        w = np.asarray(omega, dtype=float)
        wn, z = self.omega_n, self.zeta
        return np.abs(wn ** 2 / (wn ** 2 - w ** 2 + 2j * z * wn * w))


@dataclass(frozen=True)
class MracSpec:
    """MRAC settings (Sec. 4)."""

    G_m: TFSpec                     # Eq. 9
    forgetting_factor: float = 0.2  # α in Eq. 6
    p0: float = 100.0
    b_min_fraction: float = 0.05
    noise_limit_hz: float = 60.0
    # normalized least squares (Ioannou & Sun): Eqs. 4, 6 divided by m^2 = 1 + kappa phi^T P phi,
    # kappa in seconds (the adaptation rate phi^T P phi / m^2 never exceeds 1/kappa); 0 = plain Eqs. 4-6
    normalization_s: float = 0.0
    # covariance resetting P <- p0 I when a window's e_max crosses e2 right after a converged
    # (e_max < e1) window: a parameter jump discards the data recorded before it
    covariance_reset: bool = False
    # not in the paper: P-weighted projection of the LSE estimates onto a plant box,
    # "none" (the paper; b_hat near 0 handled by the b_min_fraction guard) or "box"
    projection: str = "none"
    # the box ((a1_lo, a1_hi), (a2_lo, a2_hi), (b_lo, b_hi)), absolute; resolved at load time from
    # [mrac] theta_box, else from the [tuning] a1/a2/b ranges (default 0.6-1.4 x nominal)
    theta_box: tuple | None = None
    # root lambda_1 (rad/s) of the regressor filter Lambda (workbench/sim/mrac.py); None = the
    # simulator default SimSettings.lse_lambda_1 (2 pi)
    regressor_root: float | None = None
    # not in the paper: while MRAC is active, an RST re-solve whose estimate moved by
    # more than this (max relative change per re-solve) is not applied: the active RST is kept
    # and the supervisor falls back as if e_max > e2 (a fast estimate move = a plant jump);
    # None = off (every change is applied, the paper's certainty equivalence)
    rst_max_step: float | None = None


@dataclass(frozen=True)
class WeightsSpec:
    """Weighting functions, Eqs. 10-16."""

    W_d1: TFSpec
    W_d2: TFSpec
    W_d3: TFSpec
    W_d4: TFSpec
    W_u: TFSpec
    W_p: TFSpec
    W_Delta: TFSpec


@dataclass(frozen=True)
class BumplessSpec:
    """Latent tracking triplet and reference conditioning, Sec. 7."""

    F_L: TFSpec
    T_L: TFSpec
    Q_L: TFSpec
    lam: float  # λ of e^{−λ(t−t0)}
    # form of the conditioning r1 after a switch, per direction. "exponential" is the
    # paper's r1(t0) e^{-lambda (t - t0)}; "double_pole" continues r1 with a double pole at
    # e^{-lambda h} (matches r1(t0) and its rate, but extrapolates the rate: it ran away to
    # +-0.3 m after MRAC -> H-inf hand-overs at |x_r| ~ 1 mm)
    conditioning_to_hinf: str = "exponential"
    conditioning_to_mrac: str = "double_pole"
    # the MRAC -> H-inf hand-back (not in the paper): "latent" is Sec. 7's latent loop on the
    # LVDT input with the conditioning above; "observer" runs the latent H-inf controller on the
    # LVDT signal less a nominal-plant model of the applied control's difference from its own
    # (workbench/sim/bumpless.py handback_feedback), the difference removed at lambda afterwards
    handback: str = "latent"


@dataclass(frozen=True)
class ImplementationSpec:
    """``[implementation]``: how the controller that runs at ``sample_rate_hz`` is obtained.

    ``discretization``: "direct" (default: discrete H∞ synthesis at the sample rate,
    :mod:`workbench.synthesis.discrete`, then discrete order reduction) or "tustin" (the
    reduced continuous controller discretized). ``exogenous``: discretization of the exogenous
    inputs in the direct design ("foh" or "zoh"). ``reduce_gamma_tol``: the direct route's
    reduced controller is the smallest order with a sampled-data gamma within this fraction
    of the continuous gamma_opt (or of the full discrete controller's, if that is above it).
    """

    sample_rate_hz: float
    discretization: str = "direct"
    exogenous: str = "foh"
    reduce_gamma_tol: float = 0.005


@dataclass(frozen=True)
class SynthesisSpec:
    """``[synthesis]``. ``uncertainty``: ``"included"`` (default: the uncertainty channels are
    part of the H∞ problem, as W_Δ is in the paper's Fig. 7(b)) or ``"analysis_only"`` (H∞ on
    the nominal interconnection, the uncertainty only in the μ analysis)."""

    method: str = "lmi"
    backoff: float = 1.01
    reduce_gamma_tol: float = 0.02
    uncertainty: str = "included"


@dataclass(frozen=True)
class Requirement:
    """One robustness requirement ``<metric>_max`` or ``<metric>_min``."""

    metric: str
    bound: float
    kind: str  # "max" or "min"

    def holds(self, value: float) -> bool:
        if value is None or (isinstance(value, float) and math.isnan(value)):
            return False
        return value <= self.bound if self.kind == "max" else value >= self.bound


@dataclass(frozen=True)
class Design:
    """A validated design. Build with :func:`load`; never mutate (use
    :func:`dataclasses.replace` to derive a variant).

    Two forms (``docs/design-format.md``): the paper's *template* (``[plant]`` / ``[weights]`` /
    ``[reference]`` / ``[uncertainty] structure``) and the *general* form (``[systems]``,
    ``[sums]``, ``[uncertainty.NAME]``, ``[parameters]``, ``[problem]``). ``general`` is the
    general interconnection of either (a template expands into it:
    :func:`workbench.design.template.expand_template`). The hybrid sections (``[plant]``,
    ``[reference]``, ``[filters]``, ``[mrac]``, ``[supervisor]``, ``[bumpless]``, and the
    optional ``[environment]`` / ``[tuning]``) are present only in a hybrid design
    (:attr:`is_hybrid`); the fields of the sections a design does not have are None.

    ``scenarios`` holds the ``[scenarios.NAME]`` tables (hybrid designs:
    :class:`~workbench.design.scenarios.ScenarioSpec`; others:
    :class:`~workbench.design.linear_scenarios.LinearScenario`), ``extra`` the
    ``[environment]`` section, ``tuning`` the ``[tuning]`` section
    (:class:`~workbench.design.tuning.TuningSpec`, None without one) and
    ``raw`` the whole parsed document (the design hash covers every section).
    ``uncertainty_structure`` is the template's ``[uncertainty] structure`` (None for a general
    design: its blocks come from the interconnection, ``workbench.problem.problem(design).blocks``).
    """

    meta: Meta
    plant: PlantSpec | None = None
    reference: ReferenceSpec | None = None
    G_f: TFSpec | None = None
    mrac: MracSpec | None = None
    weights: WeightsSpec | None = None
    uncertainty_structure: tuple | None = None
    supervisor: SupervisorSpec | None = None
    bumpless: BumplessSpec | None = None
    implementation: ImplementationSpec | None = None
    synthesis: SynthesisSpec = field(default_factory=SynthesisSpec)
    requirements: tuple = ()
    scenarios: Mapping[str, Any] = field(default_factory=dict)
    extra: Mapping[str, Any] = field(default_factory=dict)
    tuning: TuningSpec | None = None
    source_path: str | None = None
    raw: Mapping[str, Any] = field(default_factory=dict, repr=False, compare=False)
    general: GeneralSpec | None = None

    @property
    def name(self) -> str:
        return self.meta.name

    @property
    def is_hybrid(self) -> bool:
        """True when every hybrid section is present (the MRAC / supervisor / bumpless loop)."""
        return all(getattr(self, f) is not None for f in ("plant", "reference", "G_f", "mrac", "supervisor",
                                                           "bumpless"))

    @property
    def is_template(self) -> bool:
        """True for the paper's template form (``[plant]`` / ``[weights]``), whose synthesis plant is
        :func:`workbench.plant.generalized_plant`."""
        return self.weights is not None


# The usual metrics of a [requirements] table; a requirement key is "<metric>_max" or
# "<metric>_min" for any numeric key of report.json (docs/report-keys.md), nested keys by a
# dotted path.
_METRIC_PATH = re.compile(r"[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z0-9_]+)*")
REQUIREMENT_KEYS = (
    "gamma", "gamma_reduced", "gamma_discrete", "closed_loop_max_real_pole", "mu_upper_peak",
    "mu_lower_peak", "robust_stability_margin", "robust_performance_mu", "gain_margin_db",
    "phase_margin_deg", "disk_margin", "controller_order", "reduced_order",
    "robust_stability_margin_certified", "robust_performance_mu_certified",
)


# ---------------------------------------------------------------------------
# sections
# ---------------------------------------------------------------------------
def _meta(raw, path):
    t = table(raw, path, required=("name",), optional=("title", "source"))
    return Meta(name=string(t["name"], join(path, "name")),
                title=string(t.get("title", ""), join(path, "title")),
                source=string(t.get("source", ""), join(path, "source")))


def _plant(raw, path):
    if isinstance(raw, Mapping) and "model" in raw:
        return _model_plant(raw, path)
    t = table(raw, path, required=("a1", "a2", "b"),
               optional=("integrator_pole", "saturation_v", "valve_rate_limit_v_per_s", "valve_bandwidth_hz", "zeros"))
    a1 = number(t["a1"], join(path, "a1"), positive=True)
    a2 = number(t["a2"], join(path, "a2"), positive=True)
    b = number(t["b"], join(path, "b"))
    if b == 0:
        raise DesignError(join(path, "b"), "the input gain b must be non-zero (the plant would be uncontrollable)")
    return PlantSpec(
        a1=a1, a2=a2, b=b,
        integrator_pole=number(t.get("integrator_pole", 1e-5), join(path, "integrator_pole"), nonneg=True),
        saturation_v=number(t.get("saturation_v", 5.0), join(path, "saturation_v"), positive=True),
        valve_rate_limit_v_per_s=number(t.get("valve_rate_limit_v_per_s", math.inf),
                                         join(path, "valve_rate_limit_v_per_s"), positive=True, finite=False),
        valve_bandwidth_hz=(number(t["valve_bandwidth_hz"], join(path, "valve_bandwidth_hz"), positive=True)
                            if "valve_bandwidth_hz" in t else None),
        zeros=plant_zeros(t.get("zeros", []), join(path, "zeros"), 3 if "valve_bandwidth_hz" not in t else 4),
    )


def _model_plant(raw, path):
    """``[plant]`` with ``[plant.model]`` (any plant of the class, :mod:`workbench.design.plant_model`):
    the actuator limits, no a1 / a2 / b."""
    t = table(raw, path, required=("model",), optional=("saturation_v", "valve_rate_limit_v_per_s"))
    model = parse_plant_model(t["model"], join(path, "model"))
    b0 = float(model.polynomials(model.nominal)[1][-1])
    if b0 == 0.0:
        raise DesignError(join(path, "model"), "B_p(0) = 0: the control has no static gain to x_r")
    return PlantSpec(
        a1=math.nan, a2=math.nan, b=b0, integrator_pole=0.0, model=model,
        saturation_v=number(t.get("saturation_v", 5.0), join(path, "saturation_v"), positive=True),
        valve_rate_limit_v_per_s=number(t.get("valve_rate_limit_v_per_s", math.inf),
                                         join(path, "valve_rate_limit_v_per_s"), positive=True, finite=False))


def _reference(raw, path):
    t = table(raw, path, required=("omega_n", "zeta"),
               optional=("integrator_replacement", "synthesis_form", "bandpass_hz"))
    bp = t.get("bandpass_hz", [0.2, 60.0])
    bpp = join(path, "bandpass_hz")
    if not isinstance(bp, list) or len(bp) != 2:
        raise DesignError(bpp, "expected [low_hz, high_hz]")
    lo, hi = number(bp[0], bpp + "[0]", positive=True), number(bp[1], bpp + "[1]", positive=True)
    if not lo < hi:
        raise DesignError(bpp, f"expected low < high, got [{lo}, {hi}]")
    return ReferenceSpec(
        omega_n=number(t["omega_n"], join(path, "omega_n"), positive=True),
        zeta=number(t["zeta"], join(path, "zeta"), positive=True),
        integrator_replacement=number(t.get("integrator_replacement", 2.0),
                                       join(path, "integrator_replacement"), positive=True),
        synthesis_form=string(t.get("synthesis_form", "eq18"), join(path, "synthesis_form"), ("eq18", "eq2")),
        bandpass_hz=(lo, hi),
    )


def _mrac(raw, path):
    t = table(raw, path, required=("G_m",),
               optional=("forgetting_factor", "p0", "b_min_fraction", "noise_limit_hz", "normalization_s",
                         "covariance_reset", "projection", "theta_box", "regressor_root", "rst_max_step"))
    gm_path = join(path, "G_m")
    G_m = tf_spec(t["G_m"], gm_path, stable=True)
    dc = G_m.dc_gain()
    if not abs(dc - 1.0) < 1e-2:
        raise DesignError(gm_path, f"the reference model must have unity DC gain for tracking; got {dc:.6g}")
    return MracSpec(
        G_m=G_m,
        forgetting_factor=number(t.get("forgetting_factor", 0.2), join(path, "forgetting_factor"), nonneg=True),
        p0=number(t.get("p0", 100.0), join(path, "p0"), positive=True),
        b_min_fraction=number(t.get("b_min_fraction", 0.05), join(path, "b_min_fraction"), positive=True, hi=1.0),
        noise_limit_hz=number(t.get("noise_limit_hz", 60.0), join(path, "noise_limit_hz"), positive=True),
        normalization_s=number(t.get("normalization_s", 0.0), join(path, "normalization_s"), nonneg=True),
        covariance_reset=_flag(t.get("covariance_reset", False), join(path, "covariance_reset")),
        projection=string(t.get("projection", "none"), join(path, "projection"), ("none", "box", "physical")),
        theta_box=_theta_box(t["theta_box"], join(path, "theta_box")) if "theta_box" in t else None,
        regressor_root=(number(t["regressor_root"], join(path, "regressor_root"), positive=True)
                        if "regressor_root" in t else None),
        rst_max_step=(number(t["rst_max_step"], join(path, "rst_max_step"), positive=True)
                      if "rst_max_step" in t else None),
    )


def _theta_box(raw, path):
    """``[[a1_lo, a1_hi], [a2_lo, a2_hi], [b_lo, b_hi]]`` (absolute) of [mrac] theta_box."""
    if not isinstance(raw, list) or len(raw) != 3:
        raise DesignError(path, "expected [[a1_lo, a1_hi], [a2_lo, a2_hi], [b_lo, b_hi]] (absolute values)")
    out = []
    for i, name in enumerate(("a1", "a2", "b")):
        r, rp = raw[i], f"{path}[{i}]"
        if not isinstance(r, list) or len(r) != 2:
            raise DesignError(rp, f"expected [{name}_lo, {name}_hi]")
        lo, hi = (number(v, f"{rp}[{j}]") for j, v in enumerate(r))
        if not lo < hi:
            raise DesignError(rp, f"expected {name}_lo < {name}_hi, got [{lo}, {hi}]")
        if name in ("a1", "a2") and not lo > 0:
            raise DesignError(rp, f"{name} must stay > 0 over the box (stable plant, Eq. 7); got [{lo}, {hi}]")
        if name == "b" and lo <= 0 <= hi:
            raise DesignError(rp, f"b must not cross zero over the box; got [{lo}, {hi}]")
        out.append((lo, hi))
    return tuple(out)


# the [tuning] a1/a2/b ranges' default (workbench/design/tuning.py: fractions of the nominal
# value), the projection box of a design without a [tuning] section
_DEFAULT_BOX_FRACTION = (0.6, 1.4)


def _resolve_theta_box(mrac, plant, supervisor, tuning):
    """The projection box (``[mrac] projection = "box"`` or ``[supervisor] robust_check``):
    explicit ``[mrac] theta_box``, else the ``[tuning]`` a1/a2/b ranges of the loaded
    section (``tuning``, a :class:`~workbench.design.tuning.TuningSpec`; their default,
    0.6-1.4 x nominal, without one). The box must contain the nominal plant and keep the
    sign of b. Unchanged when neither option asks for a box."""
    if mrac.projection == "physical" and plant.model is None:
        raise DesignError("mrac.projection", "\"physical\" projects onto the image of a [plant.model]'s parameter box")
    if plant.model is not None:       # the model's parameter ranges are its box
        return replace(mrac, theta_box=plant.model.box) if mrac.projection != "none" or supervisor.robust_check else mrac
    if not (mrac.projection == "box" or supervisor.robust_check):
        return mrac
    box, where = mrac.theta_box, "mrac.theta_box"
    if box is None:
        if tuning is not None:
            box = (tuning.a1_range, tuning.a2_range, tuning.b_range)
        else:
            box = tuple(tuple(sorted((_DEFAULT_BOX_FRACTION[0] * nom, _DEFAULT_BOX_FRACTION[1] * nom)))
                        for nom in plant.theta)
        where = "mrac.projection" if mrac.projection == "box" else "supervisor.robust_check"
    if (box[2][0] > 0) != (plant.b > 0):
        raise DesignError(where, f"the projection box must keep the sign of b = {plant.b}; got b in {list(box[2])}")
    for (lo, hi), nom, k in zip(box, plant.theta, ("a1", "a2", "b")):
        if not lo <= nom <= hi:
            raise DesignError(where, f"the projection box must contain the nominal plant; {k} = {nom} "
                                     f"is outside [{lo}, {hi}]")
    return replace(mrac, theta_box=tuple(tuple(float(v) for v in r) for r in box))


def _flag(raw, path) -> bool:
    if not isinstance(raw, bool):
        raise DesignError(path, f"expected true or false, got {type(raw).__name__} {raw!r}")
    return raw


_WEIGHTS = ("W_d1", "W_d2", "W_d3", "W_d4", "W_u", "W_p", "W_Delta")


def _weights(raw, path):
    t = table(raw, path, required=_WEIGHTS)
    # weights must be stable and proper: they are realized inside P
    return WeightsSpec(**{k: tf_spec(t[k], join(path, k), stable=True) for k in _WEIGHTS})


def _uncertainty(raw, path):
    t = table(raw, path, required=("structure",))
    sp = join(path, "structure")
    s = t["structure"]
    if not isinstance(s, list) or not s:
        raise DesignError(sp, "expected a list of [rows, cols] blocks (MATLAB mussv form)")
    out = []
    for i, blk in enumerate(s):
        bp = f"{sp}[{i}]"
        if not isinstance(blk, list) or len(blk) != 2 or not all(isinstance(x, int) and not isinstance(x, bool) for x in blk):
            raise DesignError(bp, "expected [rows, cols] with integer entries")
        r, c = blk
        if r == 0 or c < 0 or (c == 0 and r == 0):
            raise DesignError(bp, "expected rows != 0 and cols >= 0 ([r, c] full, [k, 0] repeated complex, [-k, 0] repeated real)")
        out.append((r, c))
    return tuple(out)


def _bumpless(raw, path):
    t = table(raw, path, required=("F_L", "T_L", "Q_L", "lambda"),
              optional=("conditioning_to_hinf", "conditioning_to_mrac", "handback"))
    forms = ("exponential", "double_pole")
    return BumplessSpec(
        handback=string(t.get("handback", "latent"), join(path, "handback"), ("latent", "observer")),
        conditioning_to_hinf=string(t.get("conditioning_to_hinf", "exponential"),
                                    join(path, "conditioning_to_hinf"), forms),
        conditioning_to_mrac=string(t.get("conditioning_to_mrac", "double_pole"),
                                    join(path, "conditioning_to_mrac"), forms),
        F_L=tf_spec(t["F_L"], join(path, "F_L"), stable=True),
        T_L=tf_spec(t["T_L"], join(path, "T_L"), stable=True),
        Q_L=tf_spec(t["Q_L"], join(path, "Q_L"), stable=True),
        lam=number(t["lambda"], join(path, "lambda"), positive=True),
    )


def _implementation(raw, path):
    t = table(raw, path, required=("sample_rate_hz",), optional=("discretization", "exogenous", "reduce_gamma_tol"))
    return ImplementationSpec(
        sample_rate_hz=number(t["sample_rate_hz"], join(path, "sample_rate_hz"), positive=True),
        discretization=string(t.get("discretization", "direct"), join(path, "discretization"), ("direct", "tustin")),
        exogenous=string(t.get("exogenous", "foh"), join(path, "exogenous"), ("foh", "zoh")),
        reduce_gamma_tol=number(t.get("reduce_gamma_tol", 0.005), join(path, "reduce_gamma_tol"), nonneg=True,
                                hi=1.0))


def _synthesis(raw, path):
    t = table(raw, path, optional=("method", "backoff", "reduce_gamma_tol", "uncertainty"))
    return SynthesisSpec(
        method=string(t.get("method", "lmi"), join(path, "method"), ("lmi", "riccati")),
        backoff=number(t.get("backoff", 1.01), join(path, "backoff"), lo=1.0, hi=2.0),
        reduce_gamma_tol=number(t.get("reduce_gamma_tol", 0.02), join(path, "reduce_gamma_tol"), nonneg=True, hi=1.0),
        uncertainty=string(t.get("uncertainty", "included"), join(path, "uncertainty"),
                           ("included", "analysis_only")),
    )


def _requirements(raw, path, prefix=""):
    """``[requirements]``: ``<metric>_max`` / ``<metric>_min = number``. A nested table (what
    TOML makes of a bare dotted key, ``margins.measured_outputs.disk_margin_min = 0.5``) names
    a nested report key: its path is the dotted path of the tables."""
    if not isinstance(raw, Mapping):
        raise DesignError(path, "expected a table of <metric>_max / <metric>_min = number")
    out = []
    for k, v in raw.items():
        kp = join(path, k)
        if isinstance(v, Mapping):
            out.extend(_requirements(v, kp, f"{prefix}{k}."))
            continue
        metric, _, kind = k.rpartition("_")
        metric = prefix + metric
        # any numeric key of report.json may be bounded (nested ones by a dotted path, e.g.
        # margins.measured_outputs.disk_margin): which keys a run reports is known only after
        # it, so `check` names a requirement whose metric the report lacks
        if kind not in ("max", "min") or not _METRIC_PATH.fullmatch(metric):
            raise DesignError(kp, "unknown requirement; expected <metric>_max or <metric>_min, <metric> a key of "
                                  f"report.json or a dotted path into it (e.g. {', '.join(REQUIREMENT_KEYS[:3])}, "
                                  "margins.measured_outputs.disk_margin)")
        out.append(Requirement(metric=metric, bound=number(v, kp), kind=kind))
    return tuple(out)


# the paper's template: Fig. 7(b) by the paper's names
TEMPLATE_SECTIONS = ("plant", "reference", "weights", "uncertainty")
# the hybrid loop (Fig. 9): all or none, and only with the template
HYBRID_SECTIONS = ("plant", "reference", "filters", "mrac", "supervisor", "bumpless")
_HYBRID_ONLY = ("filters", "mrac", "supervisor", "bumpless", "environment", "tuning")
_COMMON = ("meta", "requirements", "synthesis", "implementation", "scenarios")
_GENERAL = ("systems", "sums", "uncertainty", "parameters", "problem")

_SECTIONS = {
    "meta": _meta, "plant": _plant, "reference": _reference, "mrac": _mrac, "weights": _weights,
    "uncertainty": _uncertainty, "supervisor": parse_supervisor, "bumpless": _bumpless,
    "implementation": _implementation, "synthesis": _synthesis,
}

# Sections that describe later stages of a hybrid design (simulation environment and named
# scenarios, tuning ranges). Their schemas live in their own modules of the design layer, which
# take the already validated sections as arguments.
_LATER_SECTIONS = {
    "environment": scenario_spec.parse_environment,
    "scenarios": scenario_spec.parse_scenarios,
    "tuning": parse_tuning,
}


def _structure_size(blocks) -> tuple:
    """(rows, cols) of a mussv block list: Δ maps cols signals to rows signals."""
    rows = sum(abs(r) if c == 0 else r for r, c in blocks)
    cols = sum(abs(r) if c == 0 else c for r, c in blocks)
    return rows, cols


def from_dict(raw: Mapping, source_path: str | None = None) -> Design:
    """Validate a parsed TOML document and build the :class:`Design` (either form)."""
    if not isinstance(raw, Mapping):
        raise DesignError("", "a design file must be a TOML document with tables")
    allowed = set(_SECTIONS) | {"filters", "requirements"} | set(_LATER_SECTIONS) | set(_GENERAL)
    unknown = sorted(set(raw) - allowed)
    if unknown:
        raise DesignError(unknown[0], f"unknown top-level section; allowed sections are {sorted(allowed)}")
    if "meta" not in raw:
        raise DesignError("meta", "missing required section")
    general = any(k in raw for k in ("systems", "problem", "sums", "parameters"))
    if general:
        return _general_design(raw, source_path)
    if not any(k in raw for k in ("plant", "weights")):
        raise DesignError("", "a design needs either [systems] and [problem] (the general form) or [plant], "
                              "[weights], [reference] and [uncertainty] (the paper's template); see "
                              "docs/design-format.md")
    return _template_design(raw, source_path)


def _template_design(raw, source_path):
    for sec in TEMPLATE_SECTIONS:
        if sec not in raw:
            raise DesignError(sec, "missing required section")
    hybrid = [sec for sec in HYBRID_SECTIONS if sec in raw and sec not in TEMPLATE_SECTIONS]
    if hybrid:
        for sec in HYBRID_SECTIONS:
            if sec not in raw:
                what = " (it holds G_f, Eq. 8)" if sec == "filters" else ""
                raise DesignError(sec, f"missing required section{what}: a hybrid design needs all of "
                                       f"{['[' + h + ']' for h in HYBRID_SECTIONS]}")
        if "implementation" not in raw:
            raise DesignError("implementation", "missing required section (the hybrid loop runs at its sample rate)")
    else:
        for sec in ("environment", "tuning"):
            if sec in raw:
                raise DesignError(sec, "belongs to the hybrid loop; a design without [filters], [mrac], "
                                       "[supervisor] and [bumpless] does not read it")
    is_hybrid = bool(hybrid)
    parts = {sec: fn(raw[sec], sec) for sec, fn in _SECTIONS.items() if sec in raw}
    parts.setdefault("synthesis", SynthesisSpec())
    rows, cols = _structure_size(parts["uncertainty"])
    if (rows, cols) != (5, 3):
        raise DesignError("uncertainty.structure", f"the blocks map {cols} signals to {rows}; the paper's problem "
                                                   "needs 3 (z, e1, e2) to 5 (w, d1..d4), e.g. [[1, 1], [4, 2]]")
    G_f = None
    if is_hybrid:
        ft = table(raw["filters"], "filters", required=("G_f",))
        G_f = tf_spec(ft["G_f"], "filters.G_f", stable=True)
        check_reference_model(parts["mrac"].G_m, parts["plant"].order, G_f)
        if parts.get("supervisor") and parts["supervisor"].guard_zeros:
            check_guard_zeros(parts["mrac"].G_m, parts["supervisor"].guard_zeros)
    reqs = _requirements(raw.get("requirements", {}), "requirements")
    try:
        gen = expand_template(parts["plant"], parts["weights"], parts["reference"],
                              uncertainty_in_synthesis=parts["synthesis"].uncertainty == "included")
    except (ArithmeticError, np.linalg.LinAlgError) as exc:
        # values that each pass their own check can still overflow once multiplied into a
        # transfer function (omega_n = 1e300 squares to inf in G_ref): say which sections
        raise DesignError("reference", "the [plant] / [reference] values give a transfer function that "
                                       f"cannot be formed in double precision ({exc}); check their magnitudes") from None
    extra, scenarios, tuning = {}, {}, None
    if is_hybrid:
        so_far = dict(parts, G_f=G_f)
        for name, parser in _LATER_SECTIONS.items():
            if name in raw:
                extra[name] = parser(raw[name], name, so_far)
        scenarios = extra.pop("scenarios", {})
        tuning = extra.pop("tuning", None)
        # the box of [mrac] projection / [supervisor] robust_check: theta_box, else the loaded [tuning] ranges
        parts["mrac"] = _resolve_theta_box(parts["mrac"], parts["plant"], parts["supervisor"], tuning)
    elif "scenarios" in raw:
        scenarios = parse_linear_scenarios(raw["scenarios"], "scenarios", gen, _base_dir(source_path))
    return Design(
        meta=parts["meta"], plant=parts["plant"], reference=parts["reference"], G_f=G_f,
        mrac=parts.get("mrac"), weights=parts["weights"], uncertainty_structure=parts["uncertainty"],
        supervisor=parts.get("supervisor"), bumpless=parts.get("bumpless"),
        implementation=parts.get("implementation"), synthesis=parts["synthesis"], requirements=reqs,
        scenarios=scenarios, extra=extra, tuning=tuning, source_path=source_path, raw=raw, general=gen,
    )


def _base_dir(source_path):
    return str(Path(source_path).resolve().parent) if source_path else str(Path.cwd())


def _general_design(raw, source_path):
    for sec in ("plant", "weights", "reference") + _HYBRID_ONLY:
        if sec in raw:
            raise DesignError(sec, "is a section of the paper's template / hybrid designs; a general design "
                                   "([systems], [problem]) does not read it")
    for sec in ("systems", "problem"):
        if sec not in raw:
            raise DesignError(sec, "missing required section (a general design needs [systems] and [problem])")
    unc_raw = raw.get("uncertainty", {})
    if isinstance(unc_raw, Mapping) and isinstance(unc_raw.get("structure"), list):
        raise DesignError("uncertainty.structure", "a general design declares [uncertainty.NAME] tables; the Δ "
                                                   "structure follows from them (structure = \"full\" or "
                                                   "\"diagonal\" inside each)")
    meta = _meta(raw["meta"], "meta")
    synthesis = _synthesis(raw.get("synthesis", {}), "synthesis")
    implementation = _implementation(raw["implementation"], "implementation") if "implementation" in raw else None
    parameters = parse_parameters(raw.get("parameters", {}), "parameters")
    names = [p.name for p in parameters]
    systems = parse_systems(raw["systems"], "systems", names)
    sums = parse_sums(raw.get("sums", {}), "sums")
    uncertainties = parse_uncertainties(unc_raw, "uncertainty", systems)
    problem = parse_problem(raw["problem"], "problem")
    gen = GeneralSpec(systems=systems, problem=problem, sums=sums, uncertainties=uncertainties,
                      parameters=parameters, uncertainty_in_synthesis=synthesis.uncertainty == "included",
                      origin="file")
    check_general(gen)
    reqs = _requirements(raw.get("requirements", {}), "requirements")
    scenarios = (parse_linear_scenarios(raw["scenarios"], "scenarios", gen, _base_dir(source_path))
                 if "scenarios" in raw else {})
    return Design(meta=meta, implementation=implementation, synthesis=synthesis, requirements=reqs,
                  scenarios=scenarios, source_path=source_path, raw=raw, general=gen)


def loads(text: str, source_path: str | None = None) -> Design:
    """Parse TOML text and validate it (see :func:`from_dict`)."""
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise DesignError("", f"not valid TOML: {exc}") from None
    return from_dict(raw, source_path)


def load(path) -> Design:
    """Load and validate a design file.

    Parameters
    ----------
    path : str or Path
        A ``.toml`` design file.

    Returns
    -------
    Design

    Raises
    ------
    DesignError
        With the key path and what was expected; ``FileNotFoundError`` is
        re-raised as a DesignError naming the file.
    """
    return loads(read_text(path), source_path=str(path))


def read_text(path) -> str:
    """The text of a design file, or a DesignError naming the file."""
    p = Path(path)
    try:
        return p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise DesignError("", f"design file not found: {p}") from None
    except (IsADirectoryError, PermissionError, UnicodeDecodeError) as exc:
        raise DesignError("", f"cannot read design file {p}: {exc}") from None


def design_hash(design: Design) -> str:
    """A stable hash of the validated content (for result stores)."""
    import hashlib
    import json

    return hashlib.sha256(json.dumps(design.raw, sort_keys=True, default=str).encode()).hexdigest()[:16]
