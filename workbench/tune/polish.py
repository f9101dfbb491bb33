"""IPOPT from the derivative-free search's best point, on the design's own supervisor options.

The job (:func:`workbench.tune.job.run_job`) selects a point by a Latin hypercube and a
compass search (:mod:`workbench.tune.refine`), both on the exact simulator. :func:`polish`
then lets IPOPT move that point on the relaxed loop model (:mod:`workbench.tune.relaxed`)
in every parameter the design's supervisor uses::

    z = (log e1, log e2, log t_p, g, log thresholds)

``g`` the reference model's pole parameters (Eq. 9, with ``[tuning].tune_G_m``), the
thresholds those of the options the design switches on (:func:`~workbench.tune.relaxed.thresholds_of`:
the performance monitor's ``perf_margin``, the engagement gate's and ``engage_check``'s
``engage_margin``, the guard's ``guard_ratio`` and ``guard_converged``, ``abort_margin`` (also
``abort_predicted``'s), ``relock_move``, ``guard_data_s``; ``guard_reset`` acts on the guard's test,
``abort_since_jump`` on the abort's record),
inside :data:`THRESHOLD_BOUNDS`; the variables of :data:`HELD` (t_p) stay at the start. The
relaxed cost is the job's paired cost (isolation against H-inf alone on the same scenario, the
stroke, saturation and effort excesses and the bumps; :class:`~workbench.tune.relaxed.RelaxedModel`
with ``reference``); its window-end pulse is the Gaussian one (``window="gauss"``). The sharpness
:data:`POLISH_SCHEDULE` (k = 3e3) is where, on the job's first four training scenarios, the
relaxed cost equals the exact one within 0.1 % and its gradient in G_m's poles the exact
simulator's central differences within 5 % (at k = 1e3 the gradient is 3-6 x smaller and of the
wrong sign on one pole; benchmarks/results/tune_ipopt.md).

IPOPT minimizes the relaxed cost plus :data:`PROXIMAL` ``||z - z0||^2 / 2`` (a pull back to the
derivative-free pick, which the exact simulator chose on the whole selection pool), with the
objective scaled to a unit start gradient and a small initial barrier (:data:`IPOPT_OPTIONS`).

What it returns is a proposal, not a result: the job simulates it, and the points at the
fractions :data:`STEP_FRACTIONS` of its move (:func:`step_candidates`), on the same selection
pool as the compass search's neighbours, takes the lowest pooled mean and keeps it only when it
is lower than the start's with the paired bootstrap's 95 % interval of the improvement above 0
(and no more runs at the cost cap than the paper's point), then reports both points on the
held-out scenarios, paired (:func:`workbench.tune.statistics.paired_bootstrap`). IPOPT's step
is fitted to its few training scenarios; the pool, 10 x as many, sets how far of it to go.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, field

import numpy as np

from workbench.design.reference_model import ReferenceModelFamily
from workbench.errors import FAILED, OK, SKIPPED
from workbench.tune.candidates import Candidate
from workbench.tune.objective import CostWeights
from workbench.tune.optimize import E2_MIN_RATIO, snap_q, solve_relaxed
from workbench.tune.relaxed import RelaxedModel, exact_costs, thresholds_of
from workbench.tune.robust import RobustnessCheck

__all__ = ["polish", "PolishRun", "THRESHOLD_BOUNDS", "POLISH_SCHEDULE", "HELD", "search_box", "point_names",
           "STEP_FRACTIONS", "step_candidates"]

# The thresholds' boxes (not in the paper). perf_margin >= 1: a monitor that ends MRAC when it is
# merely as good as H-inf would end every engagement; engage_margin <= 1: an engagement predicted
# to lose is never wanted; guard_ratio >= 1: H-inf isolating is not degraded; abort_margin >= 1:
# an MRAC as good as H-inf runs on; guard_converged: an estimate that moved 0.5-10 % over a
# window counts as converged (the recommended design: 2 %); relock_move: a lockout lifted after a
# move of 1-20 % (below guard_converged's scale a retry bets on noise; the recommended design: 5 %);
# guard_data_s: 0.1-2 s of unsaturated data in a degraded stretch (below 0.1 s, 200 steps, the
# estimate is the forgetting's transient; above 2 s the guard's slow ratio has long settled; 0.5 s).
THRESHOLD_BOUNDS = {"perf_margin": (1.0, 1.6), "perf_settle_s": (0.05, 1.0), "engage_margin": (0.5, 1.0),
                    "guard_ratio": (1.0, 2.0), "guard_settle_s": (0.1, 2.0), "guard_converged": (0.005, 0.1),
                    "abort_margin": (1.0, 1.2), "relock_move": (0.01, 0.2), "guard_data_s": (0.1, 2.0)}
# sharpness per round: at k = 1e3 the relaxed paired cost of the job's first four training
# scenarios is within ~3 % of the exact one (benchmarks/results/tune_ipopt.md); past ~1e4 the
# supervisor's comparisons are steps
POLISH_SCHEDULE = (3.0e3,)
# held at the start (not moved by IPOPT; the compass search moves it on the exact simulator): one
# grid step h of t_p moves window j's end by j steps, so the exact cost has no derivative in t_p at
# the grid's resolution (one 4-s scenario: 1.044 ... 0.994 over +-4 steps, not monotone,
# tests/tune/test_relaxed_t_p.py); the relaxed derivative is the relaxed cost's own (checked at
# step 1e-7) but that cost is rugged on the scale 1e-4 / j of log t_p, so its derivative (-145
# there) says nothing about the trend over grid steps. (Its earlier disagreement with its own
# central differences, 0 at step 1e-4, was the "no window yet" e_max leaking through the pulse
# off the grid: relaxed.E_HELD_RATIO.) Every other variable's relaxed gradient either agrees with
# the exact one (G_m's poles: within 5 %) or is ~0 where the exact cost is flat or a staircase
HELD = ("t_p",)
# a trust region: each decision variable moves at most this much in z (log units: a factor
# e^0.25 = 1.28) from the start. The exact cost is a staircase in e1, e2, t_p and the
# thresholds (tune/gradcheck.py), so the relaxed gradient there is a local guide, not a
# global one; G_m's poles get the same box (inside the [tuning] G_m box)
TRUST_LOG = 0.25
# a regularization toward the start (the derivative-free pick, chosen by the EXACT simulator on the
# whole selection pool): IPOPT minimizes J(z) + PROXIMAL ||z - z0||^2 / 2. The relaxed gradient is
# ~0.05 per unit z where it is real (G_m's poles, tune_ipopt.md) and ~1e-5 where the exact cost is a
# staircase (the thresholds): at 0.05 the pull back at the trust region's edge (0.0125 per unit z)
# is a quarter of a real gradient and 1000 x a staircase variable's, which therefore stays put
# instead of drifting on noise of the four training scenarios
PROXIMAL = 0.05
# IPOPT sees the objective scaled so that its largest start gradient is ~1 (at most x 1e3), and a
# small initial barrier: with the default mu_init = 0.1 the barrier's pull to the middle of the trust
# region (0.1 / 0.25 per unit z) was 8 x the cost's gradient, and the polish ended at its start
IPOPT_OPTIONS = {"mu_init": 1.0e-4}
OBJ_SCALE_MAX = 1.0e3
# the fractions of IPOPT's move (in z: log e1, log e2, G_m's log parameters, log thresholds) the job
# simulates on the whole selection pool (workbench.tune.job_polish): IPOPT's step is fitted to its
# few training scenarios (on the job's, the exact cost there fell 15 % while the pool's rose 0.7 %),
# and the pool chooses how far of it to go
STEP_FRACTIONS = (1.0, 0.5, 0.25)


@dataclass
class PolishRun:
    """The record of one :func:`polish` call (the tuning report's ``ipopt`` entry).

    Attributes
    ----------
    status, reason : str
        ``OK`` (IPOPT ran; ``ipopt_status`` says how it ended), ``SKIPPED`` or ``FAILED``, and why.
    start, result : dict
        The point before and after, by parameter name (:func:`point_names`).
    moved : list of dict
        ``{"name", "before", "after", "relative_change"}`` per parameter.
    gradient_start : dict
        The relaxed cost's gradient at the start (per decision variable, z units).
    relaxed_start, relaxed_end : float
        The relaxed mean cost at the last sharpness, at the start and the result.
    exact_start, exact_end : float
        The exact mean paired cost on the model's scenarios.
    """

    status: str = SKIPPED
    reason: str = "not run"
    ipopt_status: str = ""
    iterations: int = 0
    rounds: list = field(default_factory=list)
    start: dict = field(default_factory=dict)
    result: dict = field(default_factory=dict)
    moved: list = field(default_factory=list)
    gradient_start: dict = field(default_factory=dict)
    relaxed_start: float = math.nan
    relaxed_end: float = math.nan
    exact_start: float = math.nan
    exact_end: float = math.nan
    scenarios: list = field(default_factory=list)
    build_s: float = 0.0
    wall_s: float = 0.0
    cpu_s: float = 0.0

    def as_dict(self) -> dict:
        return asdict(self)


def point_names(model) -> list:
    """Names of a model's point ``(e1, e2, t_p[, *g][, *thresholds])``."""
    g = list(model.family.names) if model.tune_G_m else []
    return ["e1", "e2", "t_p"] + [f"G_m {n}" for n in g] + list(model.thresholds)


def search_box(design, spec):
    """``(t_p_min, t_p_max, e_bounds)``: the box of :func:`workbench.tune.optimize.propose_candidates`
    (the candidate box of ``[tuning]``, e widened by 2 both ways, t_p at least two steps)."""
    sup = design.supervisor
    h = float(spec.step_s)
    t_p_min = max(float(spec.min_dwell_s), 2 * h)
    t_p_max = max(float(spec.t_p_range[1]), float(sup.t_p))
    lo = min(spec.e1_range[0], sup.e1) / 2
    hi = max(spec.e1_range[1] * spec.e2_ratio[1], sup.e2) * 2
    return t_p_min, t_p_max, (lo, hi)


def polish(design, spec, K, scenarios, reference, start: Candidate, *, schedule=POLISH_SCHEDULE, max_iter=8,
           held=HELD, log=print, proximal=PROXIMAL):
    """IPOPT from ``start`` on the relaxed model of ``scenarios`` (module docstring).

    Parameters
    ----------
    design : Design
    spec : TuningSpec
    K : the job's H-infinity controller
    scenarios : list of :class:`workbench.sim.Scenario` (the job's: the selection pool's most
        informative, :func:`workbench.tune.job_polish.informative_indices`)
    reference : H-inf alone's cost rows of those scenarios (the job's ``ref/train/hinf``)
    start : Candidate (the derivative-free search's best)
    held : names of the point (:func:`point_names`) IPOPT keeps at the start (only ``"t_p"`` is
        understood: its bounds are closed on the start)
    proximal : the weight of the regularization toward the start (:data:`PROXIMAL`)

    Returns
    -------
    (PolishRun, Candidate or None)
        The record and the proposal (None when IPOPT did not move the point, or the point
        it reached is not admissible). Never raises: a failure is status ``FAILED``.
    """
    t0, c0 = time.perf_counter(), time.process_time()
    run = PolishRun(scenarios=[s.name for s in scenarios])
    try:
        thr = thresholds_of(design)
        sup = design.supervisor
        base_thr = dict(start.sup or ())
        thr_ref = tuple(float(base_thr.get(t, getattr(sup, t))) for t in thr)
        w = CostWeights.from_spec(spec, design)
        h = float(spec.step_s)
        t_p_min, t_p_max, e_bounds = search_box(design, spec)
        fam = ReferenceModelFamily.from_tf(design.mrac.G_m)
        tune_gm = bool(spec.tune_G_m)
        gm0 = tuple(start.gm) if start.gm is not None else tuple(fam.paper)
        q0 = snap_q((start.e1, start.e2, start.t_p), h, t_p_min)
        x_ref = q0 + (gm0 if tune_gm else ())
        model = RelaxedModel(design, scenarios, K, w, q_ref=x_ref, tune_G_m=tune_gm, thresholds=thr,
                             thr_ref=thr_ref, reference=reference, window="gauss")
        run.build_s = model.build_seconds
        names = point_names(model)
        x0 = list(x_ref) + list(thr_ref)
        run.start = dict(zip(names, x0))
        _, g0 = model.value_and_grad(x0, schedule[0])
        run.gradient_start = dict(zip(names, [float(v) for v in g0]))
        gkw = {}
        robust = None
        if tune_gm:
            robust = RobustnessCheck(design, spec)
            gkw = dict(gm_bounds=fam.bounds(spec.G_m_factor, spec.G_m_damping, 0.5 / h),
                       noise_limit_hz=float(design.mrac.noise_limit_hz), robust=robust)
        tb = [THRESHOLD_BOUNDS[t] for t in thr]
        # the start's thresholds may sit outside the box (a user's value): the box grows to hold them
        r = math.exp(TRUST_LOG)
        tb = [(max(min(lo, v), v / r), min(max(hi, v), v * r)) for (lo, hi), v in zip(tb, thr_ref)]
        e_bounds = (max(e_bounds[0], q0[0] / r), min(e_bounds[1], q0[1] * r))
        t_p_min, t_p_max = ((q0[2], q0[2]) if "t_p" in held else
                            (max(t_p_min, q0[2] / r), min(t_p_max, q0[2] * r)))
        if tune_gm:
            lb, ub = gkw["gm_bounds"]
            gkw["gm_bounds"] = ([max(a, g - TRUST_LOG) for a, g in zip(lb, gm0)],
                                [min(b, g + TRUST_LOG) for b, g in zip(ub, gm0)])
        free = [v for n, v in zip(names, g0) if n not in held]
        scale = float(np.clip(1.0 / max(max(abs(v) for v in free), 1e-12), 1.0, OBJ_SCALE_MAX)) if free else 1.0
        opts = dict(IPOPT_OPTIONS, obj_scaling_factor=scale)
        rec = solve_relaxed(model, [x0], t_p_min=t_p_min, t_p_max=t_p_max, e_bounds=e_bounds, schedule=schedule,
                            max_iter=max_iter, log=log, thr_bounds=tb, ipopt_options=opts, proximal=proximal,
                            **gkw)[0]
        run.ipopt_status, run.iterations, run.rounds = str(rec.get("solver_status", rec.get("reason", ""))), \
            int(rec["iterations"]), rec["rounds"]
        run.relaxed_start, run.relaxed_end = float(rec["objective_start"]), float(rec["objective"])
        x = list(snap_q(rec["q"][:3], h, t_p_min)) + list(rec["q"][3:])
        run.result = dict(zip(names, x))
        # G_m's entries are logs (of a pole, a natural frequency, a damping): their change is the
        # factor on the physical value, exp(after - before) - 1
        run.moved = [{"name": n, "before": float(a), "after": float(b),
                      "relative_change": float(math.expm1(b - a)) if n.startswith("G_m") else
                      (float((b - a) / a) if a else math.nan)} for n, a, b in zip(names, x0, x)]
        run.status, run.reason = OK, ""
        ng = model.ng
        gm = tuple(x[3:3 + ng]) if tune_gm else None
        if gm is not None and start.gm is None and np.allclose(gm, fam.paper, rtol=0, atol=1e-12):
            gm = None
        sup_new = tuple(zip(thr, x[3 + ng:])) if thr else None
        cand = Candidate(x[0], x[1], x[2], "relaxed-ipopt", gm, sup_new)
        if np.allclose(x, x0, rtol=1e-9, atol=0):
            run.reason = "IPOPT ended at its start"
            return _done(run, t0, c0), None
        if x[1] < E2_MIN_RATIO * x[0] * (1 - 1e-9):
            run.reason = "the result violates e2 >= 1.05 e1"
            return _done(run, t0, c0), None
        if robust is not None and gm is not None:
            chk = robust.check(gm)
            if not chk["admissible"]:
                run.reason = f"the result's G_m fails the robustness re-check: {chk['reason']}"
                return _done(run, t0, c0), None
        thr0 = dict(zip(thr, thr_ref))
        ex0 = exact_costs(design, scenarios, K, x_ref, w, thresholds=thr0, reference=reference)
        ex1 = exact_costs(design, scenarios, K, tuple(x[:3 + ng]), w, thresholds=dict(sup_new or ()),
                          reference=reference)
        run.exact_start = float(np.mean([r["cost"] for r in ex0]))
        run.exact_end = float(np.mean([r["cost"] for r in ex1]))
        log(f"ipopt polish: {run.ipopt_status}, {run.iterations} it; relaxed {run.relaxed_start:.4g} -> "
            f"{run.relaxed_end:.4g}, exact on its {len(scenarios)} scenarios {run.exact_start:.4g} -> "
            f"{run.exact_end:.4g}")
        return _done(run, t0, c0), cand
    except Exception as exc:  # noqa: BLE001 - the polish must never fail the job
        log(f"ipopt polish failed ({type(exc).__name__}: {exc}); the derivative-free point stays")
        run.status, run.reason = FAILED, f"{type(exc).__name__}: {exc}"[:300]
        return _done(run, t0, c0), None


def step_candidates(start: dict, result: dict, fractions=STEP_FRACTIONS) -> list:
    """The points ``z0 + a (z1 - z0)`` for ``a`` in ``fractions`` between a polish's start ``z0`` and
    its result ``z1`` (:attr:`PolishRun.start` / :attr:`PolishRun.result`, by :func:`point_names`;
    in ``z``: e1, e2 and the thresholds in log, G_m's parameters as they are, t_p as at the
    result), as Candidates of origin ``relaxed-ipopt*a``. Empty without a result."""
    if not start or not result:
        return []
    names = list(start)
    thr = [n for n in names if n not in ("e1", "e2", "t_p") and not n.startswith("G_m")]
    gm_names = [n for n in names if n.startswith("G_m")]
    out = []
    for a in fractions:
        def mix(n):
            x0, x1 = float(start[n]), float(result[n])
            if n.startswith("G_m"):
                return x0 + a * (x1 - x0)
            return float(math.exp(math.log(x0) + a * (math.log(x1) - math.log(x0))))
        gm = tuple(mix(n) for n in gm_names) if gm_names else None
        sup = tuple((n, mix(n)) for n in thr) if thr else None
        out.append(Candidate(mix("e1"), mix("e2"), float(result["t_p"]), f"relaxed-ipopt*{a:g}", gm, sup))
    return out


def _done(run, t0, c0):
    run.wall_s, run.cpu_s = time.perf_counter() - t0, time.process_time() - c0
    return run
