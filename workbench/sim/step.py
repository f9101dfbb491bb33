"""One step of the closed loop of Fig. 9 with the bumpless transfer of Fig. 13:
the loop's constants (:class:`Loop`), its state, exogenous and output signal
names, and :func:`loop_step`, the only definition of the loop.

Discretization. Every LINEAR block (plant Eq. 7, skyhook reference, G_f
Eq. 8, the LSE regressor filters, the RST controller halves, a continuous
H-infinity controller, the 100 Hz error filter) is discretized exactly by
the matrix exponential (ZOH) at ``h``; the nonlinear pieces (saturation,
rate limit, LSE Eqs. 4-6, supervisor, latent tracking) are evaluated once
per step. With ZOH every block is stable for any ``h``; accuracy needs
``h`` small against the fastest dynamics that matter: the plant's
``sqrt(a2) = 345`` rad/s, ``G_m``'s ~610 rad/s poles and ``G_f``'s 300 rad/s
(``h w <= 0.3`` at ``h = 5e-4`` s = the implementation rate 2 kHz). Steps
with ``h w_max > 1`` are rejected (:data:`MAX_H_OMEGA`).

One definition, three evaluators: :func:`loop_step` is generic over ``ops``
(:mod:`workbench.sim.ops`): numpy (batched over scenarios, exact; stepped by
:func:`workbench.sim.engine.run_batch`), casadi exact (traced, generated as C by
:mod:`workbench.sim.codegen` or evaluated by casadi's virtual machine,
:mod:`workbench.sim.compiled`) and casadi smooth (tuning, :mod:`workbench.tune.relaxed`).
The RST re-solve between chunks has its one definition in :mod:`workbench.sim.rst`.

Plant class (:class:`~workbench.sim.plant.PlantClass`): the plant state ``xp`` is
phase-variable of the plant's order ``n`` (3 for the paper, 4 with the servo valve's
pole), the estimator runs on its ``n - n_int + m + 1`` coefficients, the RST halves
have the order of ``R`` (:func:`~workbench.sim.rst.rst_structure`).

Options beyond the paper (design keys, all off in designs/zhang2005.toml; every one is
inside :func:`loop_step` except where noted, so all three evaluators get it):
``[bumpless] conditioning_to_hinf / conditioning_to_mrac`` (form of the reference
conditioning), ``[mrac] projection = "box"`` (P-weighted projection of the
estimate after each LSE step, :func:`~workbench.sim.mrac.project_box`),
``[mrac] regressor_root`` (Lambda's root), ``[supervisor] immediate_fallback``,
``[supervisor] performance_monitor`` (:func:`~workbench.sim.supervisor.performance_step`,
extra states ``pm_*``); evaluated in :func:`workbench.sim.engine.run_batch` at the
RST re-solves and passed to the step as per-chunk parameters: ``[mrac] rst_max_step``
(``hold``) and ``[supervisor] robust_check`` (``rob``, :func:`~workbench.sim.mrac.rst_robust`).

A ``[plant.model]`` (:mod:`workbench.design.plant_model`): ``xp`` is the model's own state, ``x_r``
and the payload acceleration ``zdd + x_r''`` come from its output rows (per-chunk ``Cy``, ``Dy``: a
relative degree of 2 has a feedthrough of the control), the measured base acceleration drives the
plant (``Ew``) and enters the regression as a known input (state ``xlw``), and ``[mrac] projection =
"physical"`` projects onto the image of its parameter box.

Truth plants (:mod:`workbench.sim.truth`): the plant state ``xp`` is the
model's ``n`` states followed by those of the truth plant's ``T(s)`` (the per-chunk
``Ad``, ``Bd`` are the augmented ZOH matrices; rows 0 and 2 stay ``x_r`` and
``x_r''``), and sensor quantization rounds the LVDT / accelerometer samples.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from workbench.errors import ScenarioError
from workbench.lti.realize import TFSpec, realize
from workbench.sim.bumpless import conditioning, handback_feedback, latent_tracking, triplet_gains
from workbench.sim.hinf_ctrl import builtin_controller, prepare_controller
from workbench.sim.linear import discretize, lti_output, lti_update
from workbench.sim.mrac import (box_inside, disturbance_filter, disturbance_regression, lse_step, project_box,
                                project_segment, regressor, regressor_advance, regressor_filters)
from workbench.sim.ops import NUMPY
from workbench.sim.plant import BIG, actuator_step, model_outputs, plant_class, plant_discrete, plant_step
from workbench.sim.engage import UNSTABLE_M2, EngagePredictor
from workbench.sim.reference import guard_prefilter, reference_block, reference_tf
from workbench.sim.rst import rst_structure
from workbench.sim.supervisor import (GUARD_TIME_S, HANDOVER_SHARE, degradation_onset, guard_hold, guard_step, jump_detected,
                                      performance_step, supervisor_step)
from workbench.sim.truth import BatchTruth, batch_truth

__all__ = ["SimSettings", "Loop", "loop_step", "MAX_H_OMEGA", "OUT_NAMES", "EXO_NAMES"]

MAX_H_OMEGA = 1.0
EXO_NAMES = ("zdd", "n1", "n2", "ok1", "ok2", "bear", "bear_acc", "win_end", "tick")
OUT_NAMES = ("u", "u_A", "u_L", "u_K", "u_M", "u_L1", "u_L2", "sigma", "e", "e_max", "a1_hat", "a2_hat",
             "b_hat", "x_r", "x_ref", "zdd", "xdd", "r_in", "fault")


@dataclass(frozen=True)
class SimSettings:
    """Simulator choices not in the paper (all stated here).

    lse_lambda_1 : rad/s, the root replacing the integrator in the regressor
        filter ``Lambda`` (:mod:`workbench.sim.mrac`).
    lse_scale_m : signal normalization ``y_s`` of the LSE (m).
    p_cap_factor : ``P <= p_cap_factor * p0 * I`` (bounded-gain forgetting).
    rst_period_s : RST re-solve period.
    reference_form : skyhook reference in the simulated loop, "eq2" (Sec. 2,
        default) or "eq18".
    diverge_limit_m : |x_r| beyond this (cylinder stroke) -> status "diverged".
    e_scale_m : normalization of e in the supervisor's smooth relaxation.
    """

    lse_lambda_1: float = 2 * math.pi
    lse_scale_m: float = 1.0e-4
    p_cap_factor: float = 1.0
    rst_period_s: float = 0.02
    rst_rel_change: float = 1.0e-3
    reference_form: str = "eq2"
    diverge_limit_m: float = 0.05
    e_scale_m: float = 1.0e-5


class Loop:
    """Constant (per design/controller/step) data of the loop."""

    def __init__(self, design, K, h, *, settings=SimSettings(), saturation=True, bumpless=True, mode="hybrid",
                 truth=None):
        if mode not in ("hybrid", "hinf", "mrac"):
            raise ValueError(f"mode must be 'hybrid', 'hinf' or 'mrac', got {mode!r}")
        if K is None and mode != "mrac":
            raise ValueError(f"mode {mode!r} needs the H-infinity controller: pass controller=K "
                             "(a control.StateSpace with inputs (y1 = x-z, y2 = z'')); the design has none")
        self.design, self.h, self.settings = design, h, settings
        pl = design.plant
        self.check_step(design, h)
        self.mode, self.bumpless = mode, bool(bumpless)
        # the batch's truth plants (one TruthSpec or None per row, or a BatchTruth); None:
        # the model plant (no augmentation, the operations of the model-only loop)
        self.truth = truth if (truth is None or isinstance(truth, BatchTruth)) else batch_truth(truth, design)
        self.q1 = self.q2 = 0.0
        if self.truth is not None and self.truth.quantized:
            q1, q2 = np.unique(self.truth.q1), np.unique(self.truth.q2)
            if q1.size > 1 or q2.size > 1:   # the steps are constants of the traced loop, not parameters
                raise ScenarioError("a batch needs scenarios of equal sensor quantization (truth plant "
                                    f"quantization steps {q1.tolist()} m, {q2.tolist()} m/s^2)")
            self.q1, self.q2 = float(q1[0]), float(q2[0])
        self.u_sat = pl.saturation_v if saturation else BIG
        self.du_max = pl.valve_rate_limit_v_per_s * h if (saturation and math.isfinite(pl.valve_rate_limit_v_per_s)) else BIG
        self.ref = reference_block(design, h, settings.reference_form)
        self.Gf = discretize(realize(design.G_f), h)
        # [mrac] regressor_root overrides the simulator default of Lambda's root
        self.lambda_1 = settings.lse_lambda_1 if design.mrac.regressor_root is None else design.mrac.regressor_root
        self.Fy, self.Fu = regressor_filters(design, h, self.lambda_1)
        if K is None:
            K = builtin_controller(design)   # only as a latent placeholder in mode "mrac"
        self.K, self.m_K = prepare_controller(K, h)
        self.F_L, self.T_L, self.Q_L = triplet_gains(design.bumpless)
        self.lam = design.bumpless.lam
        # conditioning form per direction ("exponential" = the paper's, "double_pole")
        self.cond_to_hinf = design.bumpless.conditioning_to_hinf
        self.cond_to_mrac = design.bumpless.conditioning_to_mrac
        sup = design.supervisor
        self.a_f = math.exp(-2 * math.pi * sup.error_filter_hz * h)
        # the plant class (workbench.sim.plant): the estimator's coefficients theta, their nominal
        # (the normalization theta_s) and the physical (a1, a2, b) the jumps and boxes are in
        self.pclass = plant_class(pl)
        self.theta_s = tuple(float(x) for x in self.pclass.normalization(self.pclass.coefficients(pl.theta)))
        nt = len(self.theta_s)
        # a [plant.model] (design/plant_model.py): its own state, output rows and the measured
        # disturbance's path (the base acceleration zdd drives x_r through B_d / A_p); the regression
        # takes the measured zdd as a known input (sim/mrac.py disturbance_filter)
        self.model_plant = self.pclass.model is not None
        self.Fw = disturbance_filter(design, h, self.lambda_1)
        self.w_lead = self.pclass.disturbance_lead if self.Fw is not None else 0.0
        self.sup = dict(a_f=self.a_f, e1=sup.e1, e2=sup.e2, lock={"hybrid": -1, "hinf": 0, "mrac": 1}[mode],
                        e_scale=settings.e_scale_m, immediate=bool(sup.immediate_fallback) and mode == "hybrid")
        # performance monitor; only in mode "hybrid"
        self.perf = bool(sup.performance_monitor) and mode == "hybrid"
        self.robust_check = bool(sup.robust_check)
        self.rst_max_step = design.mrac.rst_max_step if mode == "hybrid" else None
        self.perf_p = dict(pm_a=math.exp(-h / sup.perf_time_s), pm_margin2=sup.perf_margin ** 2,
                           pm_settle=sup.perf_settle_s, h=h)
        # [supervisor] hinf_guard / engage_gate (sim/supervisor.py guard_step): the ideal MRAC's
        # payload acceleration z'' + s^2 G_m x_ref is predicted by the filter s^2 G_m on x_ref
        self.guard = self.perf and (bool(sup.hinf_guard) or bool(sup.engage_gate))
        self.rob_needed = self.robust_check or (self.guard and bool(sup.hinf_guard) and design.mrac.theta_box is not None)
        if self.guard:
            Gm = design.mrac.G_m
            self.Gpred = discretize(realize(TFSpec(tuple(Gm.zeros) + (0.0, 0.0), tuple(Gm.poles), Gm.gain)), h)
            self.guard_p = dict(self.perf_p, e1=sup.e1, e2=sup.e2, e_scale=settings.e_scale_m,
                                guard=bool(sup.hinf_guard), gate=bool(sup.engage_gate),
                                g_ratio2=sup.guard_ratio ** 2, g_settle=sup.guard_settle_s,
                                g_margin2=sup.engage_margin ** 2, g_a=math.exp(-h / GUARD_TIME_S),
                                g_conv=sup.guard_converged, check=sup.engage_check,
                                abort2=sup.abort_margin ** 2, live=bool(sup.abort_predicted and sup.engage_check),
                                g_reset=bool(sup.guard_reset and sup.hinf_guard),
                                gate_conv=bool(sup.engage_converged and sup.engage_gate),
                                relock=float(sup.relock_move),
                                abort_jump=bool(sup.abort_since_jump and sup.abort_margin > 0),
                                g_data=float(sup.guard_data_s) if sup.hinf_guard else 0.0,
                                g_graded=bool(sup.guard_graded and sup.hinf_guard),
                                g_relock=bool(sup.guard_relock and sup.hinf_guard and sup.relock_move > 0),
                                # guard_data_s: the hand-over's reach (supervisor.handover_reach) is held
                                # to HANDOVER_SHARE of the stroke on an engagement out of saturated windows
                                g_hand=HANDOVER_SHARE * settings.diverge_limit_m,
                                g_lamh=design.bumpless.lam * h,
                                g_dpole=design.bumpless.conditioning_to_mrac == "double_pole")
        # [supervisor] guard_zeros: under a guard engagement the MRAC tracks G_m' = G_m B_m' / B_m (its
        # zeros replaced, DC gain kept): x_ref through F = B_m' B_m(0) / (B_m B_m'(0)), faded in (guard_prefilter)
        self.Fguard = (guard_prefilter(design.mrac.G_m, sup.guard_zeros, h)
                       if self.guard and sup.hinf_guard and sup.guard_zeros else None)
        # [supervisor] engage_check: the RST and H-inf predicted on the estimate's segment (sim/engage.py),
        # evaluated by the engine at the RST re-solves and passed as the per-chunk pay / m2
        self.engage = (EngagePredictor(design, K, h, reference_tf(design, settings.reference_form),
                                       sup.engage_spread, sup.engage_margin,
                                       stroke=sup.engage_stroke * settings.diverge_limit_m)
                       if self.guard and sup.engage_check else None)
        self.n_rst = max(1, int(round(settings.rst_period_s / h)))
        mr = design.mrac
        self.kappa = float(mr.normalization_s)
        self.cov_reset = bool(mr.covariance_reset)
        self.p0 = float(mr.p0)
        self.p_max = settings.p_cap_factor * self.p0
        self.P0_flat = (self.p0 * np.eye(nt)).reshape(nt * nt, 1)
        # [mrac] projection = "box": the box in the estimator's normalized units
        self.box = None
        # the plant box in the estimator's coefficients (robust check, projection)
        self.coef_box = self.pclass.coefficient_box(mr.theta_box) if mr.theta_box is not None else None
        # [mrac] projection = "physical": onto the image of the one-parameter plant box, a segment
        self.segment = None
        if mr.projection == "physical":
            seg = self.pclass.segment()
            if seg is None:
                raise ScenarioError("mrac.projection = \"physical\" needs a [plant.model] of one parameter whose "
                                    "coefficients are affine in it or in its reciprocal")
            ths = np.array(self.theta_s)
            self.segment = (tuple(float(x) for x in seg[0] / ths), tuple(float(x) for x in seg[1] / ths),
                            float(seg[2]), float(seg[3]))
        if mr.projection == "box":
            self.box = (tuple(lo / t for (lo, _), t in zip(self.coef_box, self.theta_s)),
                        tuple(hi / t for (_, hi), t in zip(self.coef_box, self.theta_s)))
            if any(t < 0 for t in self.theta_s):   # a negative nominal flips the normalized bounds
                self.box = (tuple(min(a, b) for a, b in zip(*self.box)), tuple(max(a, b) for a, b in zip(*self.box)))
        self._rows_of = None            # params: (theta_plant bytes, (Cy, Dy)) of the model's output rows
        n_xp = self.pclass.n + (self.truth.n if self.truth is not None else 0)   # model states, then T(s)'s
        n_R = rst_structure(design).n_R                                 # order of the RST halves
        self.sizes = {"xp": n_xp, "up": 1, "xr": self.ref.n, "xf": self.Gf.n, "xK": self.K.n, "uKh": 1,
                      "xly": self.pclass.n, "xlu": self.pclass.n, "th": nt, "P": nt * nt, "xC1": n_R, "xC2": n_R,
                      "e_f": 1, "run": 1,
                      "e_max": 1, "sigma": 1, "rK": 1, "rM": 1, "rKp": 1, "rMp": 1, "y1h": 1, "y2h": 1}
        if self.Fw is not None:
            self.sizes["xlw"] = self.pclass.n
        # [bumpless] handback = "observer" (sim/bumpless.py): the nominal plant's ZOH and the feedback
        # on the difference model delta; None: the paper's latent loop on the LVDT input
        self.hb = None
        if design.bumpless.handback == "observer" and mode == "hybrid" and self.bumpless:
            if self.model_plant:
                raise ScenarioError("bumpless.handback = \"observer\" needs a [plant] of the template form "
                                    "(its position is state 0 of the difference model); a [plant.model] has none")
            Ag, Bg = (np.ascontiguousarray(x[0]) for x in plant_discrete(pl.theta, h, None, self.pclass))
            self.hb = (Ag, Bg, handback_feedback(Ag, Bg, self.lam, h))
            self.sizes["xd"] = self.pclass.n
        if self.perf:
            self.sizes.update({"pm_x": 1, "pm_z": 1, "pm_q": 1, "pm_t": 1, "pm_lock": 1})
        if self.guard:
            self.sizes.update({"g_x": self.Gpred.n, "g_h": 1, "g_on": 1, "g_lock": 1, "g_m": 1, "g_x2": 1, "g_z2": 1, "g_t": 1,
                               "g_sr": 1, "g_sw": 1, "g_th": nt, "g_cv": 1, "g_q": 1, "g_cx": 1, "g_cz": 1,
                               "g_wx": 1, "g_wz": 1, "g_wq": 1})
            if self.guard_p["live"]:         # abort_predicted: H-inf's prediction held at the engagement, MRAC's slow ms
                self.sizes.update({"g_qp": 1, "g_lx": 1, "g_lz": 1})
            if self.guard_p["g_reset"]:      # guard_reset: the latch of a degraded stretch
                self.sizes["g_rs"] = 1
            if self.guard_p["abort_jump"]:   # abort_since_jump: H-inf's sums and the time since a detected jump
                self.sizes.update({"g_jx": 1, "g_jz": 1, "g_jt": 1})
            if self.guard_p["g_data"] > 0:   # guard_data_s: the estimator's data in the degraded stretch
                self.sizes["g_nd"] = 1
            if self.guard_p["relock"] > 0:   # relock_move: the estimate held when the lockout was set
                self.sizes["g_lt"] = nt
            if self.guard_p["g_relock"]:     # guard_relock: the estimate held when the guard's lock was set
                self.sizes["g_gt"] = nt
            if self.Fguard is not None:      # guard_zeros: the prefilter's state and its fade-in
                self.sizes.update({"g_f": self.Fguard.n, "g_phi": 1, "g_dz": 1})

    @staticmethod
    def check_step(design, h):
        if not (h > 0 and math.isfinite(h)):
            raise ScenarioError(f"step_s must be positive, got {h}")
        pl = design.plant
        w = [plant_class(pl).fastest(pl.theta), max(abs(complex(p)) for p in design.mrac.G_m.poles),
             max(abs(complex(p)) for p in design.G_f.poles)]
        wmax = max(w)
        if h * wmax > MAX_H_OMEGA:
            raise ScenarioError(f"step_s = {h:g} s is too coarse for the dynamics: the fastest kept pole is "
                                f"{wmax:.4g} rad/s and h*w = {h * wmax:.3g} > {MAX_H_OMEGA} "
                                f"(use step_s <= {MAX_H_OMEGA / wmax:.3g} s)")

    # -- initial state ----------------------------------------------------
    def initial_state(self, theta0):
        """The state at t = 0 for initial estimates ``theta0`` (rows of the estimator's
        coefficients, :meth:`~workbench.sim.plant.PlantClass.coefficients`)."""
        th0 = np.atleast_2d(theta0)
        B = th0.shape[0]
        s = {k: np.zeros((n, B)) for k, n in self.sizes.items()}
        s["th"] = (th0 / np.array(self.theta_s)).T.copy()
        s["P"] = np.tile(self.P0_flat, (1, B))
        s["e_max"][:] = 1.0e3                       # no window finished yet: "not identified"
        if "g_wq" in s:
            s["g_wq"][:] = 1.0e3                    # no window finished yet: no record of H-inf's isolation
        s["sigma"][:] = 1.0 if self.mode == "mrac" else 0.0
        return s

    def params(self, theta_plant, Rst_blocks, guard_ok, plant_d=None, hold=None, rob=None, pay=None, m2=None,
               qh=None):
        """Per-chunk parameters; ``plant_d`` = ``plant_discrete(theta_plant, h)``
        if the caller already has it (it changes only at plant jumps)."""
        Ad, Bd = plant_discrete(theta_plant, self.h, self.truth, self.pclass) if plant_d is None else plant_d
        (P1, G1, C1, D1), (P2, G2, C2, D2) = Rst_blocks
        # C_L1's C G (the re-solve's mtimes(C1, G1)): summed in casadi's order (NumpyOps.mm)
        g1 = NUMPY.mm(C1, G1)[:, 0, 0][None, :]
        extra = {}
        if self.model_plant:        # the model's disturbance column and output rows at each row's parameters
            # (the rows change at plant jumps only: the last plants' rows kept)
            key = np.asarray(theta_plant, float).tobytes()
            if self._rows_of is None or self._rows_of[0] != key:
                self._rows_of = (key, model_outputs(theta_plant, self.pclass, self.truth)[2:])
            Cy, Dy = self._rows_of[1]
            extra = {"Ew": np.ascontiguousarray(Bd[:, :, 1:2]), "Cy": Cy, "Dy": Dy}
            Bd = np.ascontiguousarray(Bd[:, :, :1])
        return {**extra, "g1": g1, "Ad": Ad, "Bd": Bd, "P1": P1, "G1": G1, "C1": C1, "P2": P2, "G2": G2, "C2": C2, "D2": D2,
                "guard": np.asarray(guard_ok, float)[None, :],
                "hold": (np.zeros(g1.shape[1]) if hold is None else np.asarray(hold, float))[None, :],
                "rob": (np.ones(g1.shape[1]) if rob is None else np.asarray(rob, float))[None, :],
                "pay": (np.ones(g1.shape[1]) if pay is None else np.asarray(pay, float))[None, :],
                "m2": (np.zeros(g1.shape[1]) if m2 is None else np.asarray(m2, float))[None, :],
                "qh": (np.full(g1.shape[1], UNSTABLE_M2) if qh is None else np.asarray(qh, float))[None, :]}


def _row(x, i):
    return x[i:i + 1]


def _inside_box(th, P, lo, hi, ops):
    """Where :func:`~workbench.sim.mrac.project_box` returns ``th`` itself (its ``P`` not read)."""
    return box_inside(th, lo, hi, ops)


def loop_step(L: Loop, s: dict, x: dict, P: dict, ops=NUMPY):
    """One integration step of the whole loop (pure; generic over ``ops``).

    Parameters
    ----------
    L : Loop (constants), s : state rows, x : exogenous rows at this step
    (:data:`EXO_NAMES`), P : per-chunk parameters (plant and RST matrices,
    guard flag).

    Returns
    -------
    (s_next, out) with ``out`` a dict over :data:`OUT_NAMES`.
    """
    h = L.h
    # -- sensors with the fault reaction (hold last sample) --
    # x_r: state 0 of the template's plants, the model's position row C_y[0] (no feedthrough)
    x_r = ops.mv(P["Cy"], s["xp"])[0:1] if L.model_plant else _row(s["xp"], 0)
    m1, m2 = x_r + x["bear"] + x["n1"], x["zdd"] + x["n2"]
    if L.q1:                                       # truth plant: quantized LVDT samples
        m1 = ops.quantize(m1, L.q1)
    if L.q2:
        m2 = ops.quantize(m2, L.q2)
    y1 = ops.where(x["ok1"], m1, s["y1h"])
    y2 = ops.where(x["ok2"], m2, s["y2h"])
    fault = 1.0 - x["ok1"] * x["ok2"]
    bad = fault + (1.0 - P["guard"]) - fault * (1.0 - P["guard"])      # logical OR of indicators
    sigma = s["sigma"]
    bl = 1.0 if L.bumpless else 0.0
    decay = conditioning(1.0, L.lam, h)
    trip = {"F_L": L.F_L, "T_L": L.T_L, "Q_L": L.Q_L}
    # -- skyhook reference (Eq. 2 / 18) and G_f (Eq. 8) ---------------------
    x_ref = lti_output(s["xr"], y2, L.ref, ops)
    x_ref_m = x_ref       # the reference the MRAC tracks (guard_zeros: prefiltered during a guard engagement)
    if L.Fguard is not None:
        x_ref_m = x_ref + s["g_phi"] * (lti_output(s["g_f"], x_ref, L.Fguard, ops) - x_ref)
    y_f = lti_output(s["xf"], y1, L.Gf, ops)
    # -- MRAC: C_L2 = -S/R on y_f, C_L1 = T/R on r_in ------------------------
    u_L2 = ops.mv(P["C2"], s["xC2"]) + ops.mv(P["D2"], y_f)
    u_L1 = ops.mv(P["C1"], s["xC1"])
    u_M = u_L1 + u_L2
    act = {"u_sat": L.u_sat, "du_max": L.du_max}
    # The latent loops track the control as APPLIED (after saturation and rate
    # limit): what the plant really receives is what the latent controller
    # must reproduce at the switch (a latent loop tracking an unconstrained
    # u_A would wind up while the active controller saturates).
    u_pM = actuator_step(u_M, s["up"], act, ops)            # applied u if MRAC is active
    # -- H-infinity controller: inputs (y1 + r_K, y2) ------------------------
    K = L.K
    ys = [y1, y2][:K.D.shape[1]]                         # the measured signals the controller takes
    if L.hb is not None:
        # observer hand-back: the LVDT signal less the nominal model's part of the position that is
        # due to the applied control differing from the controller's own (sim/bumpless.py)
        ys = [y1 - _row(s["xd"], 0)] + ys[1:]
    yK0 = ops.vcat(ys)
    Kfree = ops.mv(K.C @ K.A, s["xK"]) + ops.mv(K.C @ K.B + K.D, yK0)
    gK = float((K.C @ K.B[:, :1] + K.D[:, :1])[0, 0])
    # the latent output answers r one step later: track the one-step (linear)
    # extrapolation of the applied control
    rK_track = latent_tracking(2.0 * u_pM - s["up"], Kfree, gK, trip, ops)   # MRAC -> H-inf direction
    # reference conditioning (Fig. 13) continued with a double pole at e^{-lambda h}:
    # r[k] = 2a r[k-1] - a^2 r[k-2] matches r1(t0) AND its rate at the switch, then
    # decays like (1 + c (t - t0)) e^{-lambda (t - t0)}; holding r1(t0) with its rate cut
    # to zero (the plain r1(t0) e^{-lambda(t-t0)}) kicks C_L1, whose gain is ~3e7/s.
    # MRAC -> H-inf defaults to the paper's r1(t0) e^{-lambda (t - t0)}; the double-pole
    # continuation extrapolates r_K's rate and ran away to +-0.3 m at |x_r| ~ 1 mm hand-overs
    condK = (2.0 * decay * s["rK"] - decay * decay * s["rKp"]) if L.cond_to_hinf == "double_pole" else decay * s["rK"]
    condM = (2.0 * decay * s["rM"] - decay * decay * s["rMp"]) if L.cond_to_mrac == "double_pole" else decay * s["rM"]
    tick = x["tick"]
    if L.hb is None:
        rK = ops.where(sigma, bl * rK_track, bl * condK)
        yK = ops.vcat([y1 + rK] + ys[1:])
        u_K = ops.where(tick, ops.mv(K.C, s["xK"]) + ops.mv(K.D, yK), s["uKh"])
    else:
        # observer hand-back: no fictitious signal in K's input; the difference steered by F delta, and
        # after the hand-back the applied control's jump (held in r_K under MRAC) conditioned at the
        # output only, r_K(t0) e^{-lambda (t - t0)}, where it enters no controller state
        r_out = ops.where(sigma, 0.0 * sigma, decay * s["rK"])
        yK = yK0
        u_K = ops.where(tick, ops.mv(K.C, s["xK"]) + ops.mv(K.D, yK) + ops.mv(L.hb[2], s["xd"]) + r_out, s["uKh"])
    # -- switch (sigma: 0 H-inf active, 1 MRAC active) -----------------------
    u_A = ops.where(sigma, u_M, u_K)
    u_L = ops.where(sigma, u_K, u_M)
    u_p = actuator_step(u_A, s["up"], act, ops)
    # -- latent loop of Sec. 7.2 on C_L1: u_L1 -> u_A - u_L2 (Eq. 25) -------
    M1free = ops.mv(P["C1"], ops.mv(P["P1"], s["xC1"]) + ops.mv(P["G1"], x_ref_m))
    g1 = P["g1"]
    # C_L2's feedthrough -s3 multiplies y_f[k+1], known now (G_f strictly proper: y_f[k+1] =
    # C_f xf[k+1]); with y_f[k] instead, the error -s3 (y_f[k+1] - y_f[k]) is ~1 V per step
    # after a plant jump (s3 ~ 3e4 V/m for the jumped plant against ~200 nominal)
    xf_next = lti_update(s["xf"], y1, L.Gf, ops)
    y_f_next = lti_output(xf_next, 2.0 * y1 - s["y1h"], L.Gf, ops)
    u_L2_next = ops.mv(P["C2"], ops.mv(P["P2"], s["xC2"]) + ops.mv(P["G2"], y_f)) + ops.mv(P["D2"], y_f_next)
    rM_track = latent_tracking(2.0 * u_p - s["up"] - u_L2_next, M1free, g1, trip, ops)   # Eq. 25 at k+1
    rM = ops.where(sigma, bl * condM, bl * rM_track)
    r_in = x_ref_m + rM
    # LSE frozen while the amplifier saturates: saturated, violently oscillating
    # data (an unstable MRAC after a plant jump) bias the sampled-data regression
    sat_now = ops.lt(L.u_sat, ops.abs(u_A))
    freeze = fault + sat_now - fault * sat_now
    # -- LSE (Eqs. 4-6) -------------------------------------------------------
    xly, xlu = regressor_advance(s["xly"], s["xlu"], s["y1h"], y1, s["up"], L.Fy, L.Fu, ops)
    z, phi = regressor(xly, xlu, y1, L.Fy, L.Fu, ops)
    if L.Fw is not None:                   # the measured base acceleration as a known input (ZOH, as the plant)
        xlw = ops.mv(L.Fw.A, s["xlw"]) + ops.mv(L.Fw.B, s["y2h"])
        z, phi = disturbance_regression(z, phi, xlw, L.Fw, L.w_lead, ops)
    th, Pc, e = lse_step(s["th"], s["P"], z, phi,
                         {"theta_s": L.theta_s, "y_s": L.settings.lse_scale_m, "h": h,
                          "alpha": L.design.mrac.forgetting_factor,
                          "p_max": L.p_max, "freeze": freeze,
                          "kappa": L.kappa}, ops)
    if L.box is not None:
        # [mrac] projection = "box": the estimate itself inside the box (the compiled step evaluates
        # the active sets only for a group of scenarios not all inside: ops.deferred)
        th = ops.deferred(project_box, th, (Pc, L.box[0], L.box[1]), _inside_box)
    if L.segment is not None:
        th = project_segment(th, Pc, *L.segment, ops)           # [mrac] projection = "physical"
    # -- supervisor (Eq. 19, Fig. 10) -----------------------------------------
    sup = supervisor_step({k: s[k] for k in ("e_f", "run", "e_max", "sigma")}, e, x["win_end"], bad, L.sup, ops,
                          hold=P["hold"] if L.rst_max_step else None,
                          block=(1.0 - P["rob"]) if L.robust_check and L.mode == "hybrid" else None)
    # covariance resetting (plant-jump detection, design key mrac.covariance_reset): on the
    # step at which the window's running max of |e_f| first exceeds e2 (so that this window's
    # Eq. 19 value will exceed e2) right after a converged window (last e_max < e1), and not in
    # a window poisoned by a fault, restart Eq. 6 from P(0) = p0 I: the data recorded before a
    # plant jump are discarded at once. Without it forgetting (memory 1/alpha = 5 s) mixes pre-
    # and post-jump data, whose least-squares compromise is theta_hat -> c theta with c << 1
    # (phi^T theta ~ 0 fits both data sets to within z = p^3/Lambda y, ~3 % of the regressor).
    # It is not deferred to the window end: 0.5 s of mixed data already collapse theta_hat.
    if L.cov_reset or L.perf:
        reset = jump_detected(s, sup, x["win_end"], L.sup, ops)
    g_rs, cov = None, reset if (L.cov_reset or L.perf) else None
    if L.guard and L.guard_p["g_reset"]:
        # [supervisor] guard_reset: H-inf's degradation resets the covariance like a detected jump; it
        # lifts no lockout (a guard engagement that failed would be retried at every degraded stretch)
        onset, g_rs = degradation_onset(s, L.guard_p, ops)
        cov = cov + onset - cov * onset
    if L.cov_reset:
        Pc = ops.where(cov, 0.0 * Pc + L.P0_flat, Pc)
    xp = s["xp"]
    if L.model_plant:      # x_r'' = C_y[1] x + D_y[1] [u; zdd]: relative degree 2 has a feedthrough of u
        Dy = P["Dy"]
        xdd = (x["zdd"] + ops.mv(P["Cy"], xp)[1:2] + ops.mv(Dy, ops.vcat([u_p, x["zdd"]]))[1:2] + x["bear_acc"])
    else:
        xdd = x["zdd"] + _row(xp, 2) + x["bear_acc"]           # payload acceleration (isolated mass)
    pm = {}
    if L.guard:                                            # a guard engagement ends by the monitor
        sup = dict(sup, sigma=guard_hold(s, sup["sigma"], bad, ops))
    if L.perf:                                             # [supervisor] performance_monitor
        pm, sig_pm = performance_step({k: s[k] for k in ("pm_x", "pm_z", "pm_q", "pm_t", "pm_lock", "sigma")},
                                      xdd, x["zdd"], sup["sigma"], reset, L.perf_p, ops)
        sup = dict(sup, sigma=sig_pm)
    gs = {}
    if L.guard:                                            # [supervisor] hinf_guard / engage_gate
        xdd_pred = x["zdd"] + lti_output(s["g_x"], x_ref, L.Gpred, ops)
        live = L.guard_p["live"]
        gs, lock, sig_g = guard_step({k: s[k] for k in ("sigma", "e_max", "g_h", "g_on", "g_lock", "g_m", "g_x2",
                                                           "g_z2", "g_t", "g_sr", "g_sw", "g_th", "g_cv", "g_q", "g_cx", "g_cz",
                                                           "g_wx", "g_wz", "g_wq") + (("g_qp", "g_lx", "g_lz") if live else ())
                                      + (("pm_lock", "g_lt") if "g_lt" in L.sizes else ())
                                      + (("g_jx", "g_jz", "g_jt") if L.guard_p["abort_jump"] else ())
                                      + (("g_nd", "rM") if "g_nd" in L.sizes else ())
                                      + (("g_gt",) if "g_gt" in L.sizes else ())}
                                     | ({"rM_now": rM} if "g_nd" in L.sizes else {}),
                                        pm, sup["sigma"], sup["e_max"], sup["run"],
                                        reset, P["rob"], xdd, x["zdd"], xdd_pred, sat_now, x["win_end"], s["th"],
                                        P["pay"], P["m2"], L.guard_p, ops, qh=P["qh"] if live else None)
        gs["g_x"] = lti_update(s["g_x"], x_ref, L.Gpred, ops)
        if g_rs is not None:
            gs["g_rs"] = g_rs
        if L.Fguard is not None:
            # guard_zeros: the prefilter runs on x_ref throughout (no state to start at the switch); its
            # weight follows the guard's engagement flag at the conditioning's rate e^{-lambda h}, so the
            # reference the MRAC tracks moves from x_ref to F x_ref (and back) without a step
            # the flag g_dz: the engagement in force was made while H-inf was degraded (its fast ratio
            # above guard_ratio^2 on the step of the rise of sigma: the guard's engagements and the
            # error supervisor's out of a degraded H-inf alike), held while MRAC stays on
            rise = sig_g - sigma
            deg = ops.lt(L.guard_p["g_ratio2"], pm["pm_x"] / (pm["pm_z"] + 1e-12))
            gs["g_dz"] = ops.where(rise * ops.lt(0.0, rise), deg, s["g_dz"]) * sig_g
            gs["g_f"] = lti_update(s["g_f"], x_ref, L.Fguard, ops)
            gs["g_phi"] = decay * s["g_phi"] + (1.0 - decay) * s["g_dz"]
        pm = dict(pm, pm_lock=lock)
        sup = dict(sup, sigma=sig_g)
    # -- state update ----------------------------------------------------------
    hb = {}
    if L.hb is not None:
        rK = ops.where(sigma, u_p - u_K, r_out)     # under MRAC: the jump a hand-back now would make
        # delta[k+1] = (A + B F) delta + B (u_p - u_K) while MRAC is active: u_K already holds F delta,
        # so under MRAC this is A delta + B (u_p - K(...)), the nominal plant driven by the difference
        Ag, Bg, Fg = L.hb
        d = s["xd"]
        hb["xd"] = ops.mv(Ag + Bg @ Fg, d) + ops.mv(Bg, ops.where(sigma, u_p - u_K, r_out))
    sn = {
        "xp": (plant_step(xp, u_p, P["Ad"], P["Bd"], ops) + ops.mv(P["Ew"], x["zdd"])) if L.model_plant
              else plant_step(xp, u_p, P["Ad"], P["Bd"], ops), "up": u_p,
        "xr": lti_update(s["xr"], y2, L.ref, ops), "xf": xf_next,
        "xK": ops.where(tick, lti_update(s["xK"], yK, K, ops), s["xK"]) if K.n else s["xK"],
        "uKh": u_K,
        "xly": xly, "xlu": xlu, **({"xlw": xlw} if L.Fw is not None else {}),
        "th": th, "P": Pc,
        "xC1": ops.mv(P["P1"], s["xC1"]) + ops.mv(P["G1"], r_in),
        "xC2": ops.mv(P["P2"], s["xC2"]) + ops.mv(P["G2"], y_f),
        "rK": rK, "rM": rM, "rKp": s["rK"], "rMp": s["rM"], "y1h": y1, "y2h": y2, **sup, **pm, **gs, **hb,
    }
    ths = L.theta_s
    a1_hat, a2_hat, b_hat = L.pclass.physical([_row(s["th"], i) * ths[i] for i in range(len(ths))])
    out = {"u": u_p, "u_A": u_A, "u_L": u_L, "u_K": u_K, "u_M": u_M, "u_L1": u_L1, "u_L2": u_L2,
           "sigma": sigma, "e": e, "e_max": s["e_max"], "a1_hat": a1_hat, "a2_hat": a2_hat, "b_hat": b_hat,
           "x_r": x_r, "x_ref": x_ref, "zdd": x["zdd"],
           "xdd": xdd, "r_in": r_in, "fault": bad}
    return sn, out
