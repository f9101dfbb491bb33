"""A differentiable (smoothly relaxed) casadi model of the hybrid loop over a
training batch, in the supervisor parameters ``q = (e1, e2, t_p)`` (Sec. 6.1,
Eq. 19, Fig. 10) and, with ``tune_G_m``, the poles of the reference model
``G_m`` (Eq. 9).

One definition of the loop
--------------------------
The step is :func:`workbench.sim.engine.loop_step` itself, traced with casadi
operations (:class:`RelaxedOps`, a thin subclass of the simulator's
:class:`~workbench.sim.ops.CasadiOps`); nothing here restates a plant,
controller, LSE, supervisor or bumpless equation. The :class:`Loop` is built
exactly as :func:`~workbench.sim.engine.run_batch` builds it; only its
supervisor dict gets symbolic ``e1``, ``e2`` and the exogenous window-end row
is replaced by a function of the symbolic ``t_p``.

Relaxations (sharpness ``k``, annealed by :mod:`workbench.tune.optimize`)
-------------------------------------------------------------------------
* the simulator's smooth set (:class:`CasadiOps` with ``sharpness = k``):
  ``max(a, b) = b + softplus(k (a - b)) / k`` (the Eq. 19 running maximum,
  arguments normalized by ``e_scale_m``), ``sat`` from two softplus maxima
  (amplifier saturation and valve rate limit, volts),
  ``lt(a, b) = sigmoid(k (b - a))`` (the Fig. 10(b) hysteresis comparisons
  and the saturation freeze of the LSE), ``where(c, a, b) = c a + (1 - c) b``
  (the switch: a relaxed ``sigma`` in (0, 1) blends ``u_M`` and ``u_K``);
* ``|x|`` is kept EXACT (``fabs``): it is Lipschitz with a derivative almost
  everywhere (zero crossings of a continuous signal are isolated), and the
  simulator's smooth ``sqrt(x^2 + 1/k^2)`` is applied to ``e_f`` in metres
  before the ``e_scale`` normalization (``1/k`` metres >> e1 ~ 2e-5 m), which
  would swamp the supervisor for any usable ``k``;
* window ends (Eq. 19 decides at ``t = j t_p``): step ``i`` ends a window when
  its end time ``(i + 1) h`` is the step instant nearest a multiple of
  ``t_p``. With ``c_i = cos(2 pi (i+1) h / t_p)`` and
  ``c_* = cos(pi h / t_p)`` (the value half a step from a multiple),
  ``v_i = (c_i - c_*) / (1 - c_*)`` is 1 exactly at a multiple, 0 half a step
  away and ``~ -3`` one step away; the indicator is ``v_i > 0`` exactly and
  ``sigmoid(k_w v_i)`` relaxed, by default ``k_w = k / 25`` (``k = 100``:
  0.98 at the window end, 6e-6 one step away; ``k = 30``: 0.77 and 0.027, a
  pulse smeared over +-1 step, which is what gives ``t_p`` a useful
  gradient: with a sharp pulse the relaxed cost is a staircase in ``t_p``
  whose steps are one step ``h`` of window-end position wide). For ``t_p`` an integer multiple of ``h``
  the exact indicator equals the simulator's ``win_end`` row. Off the grid the pulse's peak
  is below 1, and ``where(win_end, run, e_max)`` keeps the part ``1 - peak`` of the old
  ``e_max``: of the "no window yet" value 1e3 m (and of a fault's ``POISON``) that part alone
  is >> e2 (1e-4 relative off the grid: ~0.1 m for several windows, MRAC never engaged and the
  relaxed cost jumped to H-inf alone's off the grid). The traced step therefore holds the
  running maximum and ``e_max`` at most ``E_HELD_RATIO e2``: every use of them is a comparison
  with ``e1`` or ``e2`` (the fault test ``run < POISON / 2`` reads the step's own, unclipped
  value), so the 0/1 functions are unchanged and the exact-operation trace is still the
  simulator;
* objective pieces: the switch indicator is ``|sigma_i - sigma_{i-1}|``
  (exact for 0/1 sigma), the bump of one switch is a log-sum-exp maximum
  (sharpness ``k`` per volt) of ``|d2u|`` over the +-2 steps of
  :func:`workbench.sim.metrics.control_bumps` (second difference), and "converged" is
  ``sigmoid(k (tol - r) / tol)`` with ``r = max_i |theta_hat_i - theta_i| /
  |theta_i|``. The per-scenario cap at ``failure_cost`` is kept exact
  (``fmin``). The relaxed ``|du|`` is ``sqrt(du^2 + 1e-12)``.

Supervisor units: the model sets the supervisor's ``e_scale`` (which cancels
in the exact operations) to ``w_e k`` so that the hysteresis comparisons and
the running maximum have a width of ``w_e`` metres, independent of ``k`` for
the actuator (volts): default ``w_e = 5e-4 / k`` (``k = 100``: 5e-6 m, e1/4).

Frozen RST schedule, differentiable in G_m
------------------------------------------
The simulator re-solves the RST controller outside the step (the numpy
:func:`~workbench.sim.mrac.rst_solve` and the ZOH of
:func:`~workbench.sim.mrac.rst_blocks`, every ``rst_period_s``), from the
estimates ``theta_hat`` of the run. The model takes the per-chunk parameters
of an EXACT run at a reference point (``run_batch(...).schedule``: the
plant after jumps, the Diophantine guard, and the estimate each RST was
solved at) and holds the estimates at which the RST is re-solved fixed;
``theta_hat`` is still simulated (and differentiated) inside the model.
:mod:`workbench.tune.optimize` refreshes the schedule at each new optimum
(an outer fixed-point iteration).

With ``tune_G_m`` the reference model's poles (Eq. 9,
:class:`~workbench.design.reference_model.ReferenceModelFamily`) are decision
variables too: for each RST chunk the Diophantine solve is the linear map
:func:`~workbench.sim.mrac.rst_linear_map` of ``A_m A_o`` at the chunk's
frozen estimate, and :func:`~workbench.sim.mrac.rst_from_map` and
:func:`~workbench.sim.mrac.rst_blocks` (ZOH by a fixed-squarings Taylor
matrix exponential) are traced with casadi, so the RST matrices are
differentiable functions of ``G_m``'s parameters ``g``. The per-chunk
parameters are ``P_exact + F(g) - F(g_ref)``: EXACTLY the simulator's at
``g = g_ref`` (bit for bit: the same casadi function evaluated at the same
point), and ``F(g)`` up to the constant offset ``P_exact - F(g_ref)``
(the casadi and numpy solves agree to ~1e-12 relative; for the paper's
Eq. 9, whose rounded gain gives DC gain 0.99977, the offset also carries
that 0.02 % of ``T``). At ``q = q_ref`` with exact operations the model
reproduces the exact simulator (tested), with or without ``tune_G_m``.
"""

from __future__ import annotations

import copy
import math
import time

import numpy as np

from workbench import sim
from workbench.design.reference_model import ReferenceModelFamily
from workbench.errors import OK, ScenarioError
from workbench.sim.compiled import loop_par_shapes, pack_params
from workbench.sim.engine import EXO_NAMES, SimSettings, loop_step, run_batch
from workbench.sim.linear import expm_squarings
from workbench.sim.mrac import ccf, rst_blocks, rst_from_map, rst_linear_map, rst_solve
from workbench.sim.ops import CasadiOps
from workbench.sim.rst import rst_structure
from workbench.sim.scenario import exogenous
from workbench.tune.evaluate import cost_row, design_with
from workbench.tune.objective import CostWeights

__all__ = ["RelaxedOps", "RelaxedModel", "check_params", "exact_costs", "split_point", "Y_NAMES", "RST_KEYS",
           "THRESHOLDS", "thresholds_of", "design_with_thresholds"]

Y_NAMES = ("u", "sigma", "xdd", "zdd", "a1_hat", "a2_hat", "b_hat", "x_r")
WINDOW_SHARPNESS_RATIO = 0.04     # k_w = k / 25 (module docstring)
DEFAULT_WE_K = 5.0e-4             # supervisor width w_e = 5e-4 / k metres (k = 100: 5e-6 m = e1 / 4)
TERM_SHARPNESS = 1.0e4            # the smooth max(0, .) of the paired cost's excess terms (cost units)
E_HELD_RATIO = 2.0                # the supervisor's running max and e_max held at most 2 e2 (traced step)
GAUSS_WIDTH_STEPS = 0.35          # window="gauss": the window-end pulse's standard deviation, in steps h

# The supervisor options' thresholds the model can take as decision variables: name ->
# (the Loop's parameter dict, its key, the map from the [supervisor] value to that entry).
# The performance monitor compares mean squares, so its margins enter squared.
THRESHOLDS = {
    "perf_margin": ("perf_p", "pm_margin2", lambda v: v * v),
    "perf_settle_s": ("perf_p", "pm_settle", lambda v: v),
    "engage_margin": ("guard_p", "g_margin2", lambda v: v * v),
    "guard_ratio": ("guard_p", "g_ratio2", lambda v: v * v),
    "guard_settle_s": ("guard_p", "g_settle", lambda v: v),
    "guard_converged": ("guard_p", "g_conv", lambda v: v),
    "abort_margin": ("guard_p", "abort2", lambda v: v * v),
    "relock_move": ("guard_p", "relock", lambda v: v),
    "guard_data_s": ("guard_p", "g_data", lambda v: v),
}
# the options whose on/off test reads the threshold's value: with a symbolic threshold the model
# sets the flag instead (the simulator's guard_step reads it before the value)
_ON_FLAGS = {"abort2": "abort_on", "relock": "relock_on", "g_data": "g_data_on"}


def thresholds_of(design) -> tuple:
    """The supervisor thresholds a design's options use (:data:`THRESHOLDS` names, in that
    order): the performance monitor's margin with ``performance_monitor``, the engagement
    margin with ``engage_gate`` (with ``engage_check`` also the margin of its test on the
    estimate's segment), the guard ratio and the converged-estimate tolerance with
    ``hinf_guard``, the abort margin when ``abort_margin`` is on (also the margin of
    ``abort_predicted``), the move that lifts a lockout when ``relock_move`` is on (the gate and
    the guard run only beside the monitor, :class:`~workbench.sim.step.Loop`), the data that lets
    the guard accept an estimate out of saturated windows with ``guard_data_s``. ``guard_reset``
    has no threshold of its own: it acts on the guard's degradation test (``guard_ratio``);
    ``abort_since_jump`` neither (its time is ``GUARD_TIME_S``): it acts on the abort's record
    (``abort_margin``), and the hand-over test of ``guard_data_s`` on its share
    ``HANDOVER_SHARE`` of the stroke."""
    sup = design.supervisor
    out = []
    if sup.performance_monitor:
        out.append("perf_margin")
        if sup.engage_gate:
            out.append("engage_margin")
        if sup.hinf_guard:
            out += ["guard_ratio", "guard_converged"]
        if (sup.engage_gate or sup.hinf_guard) and sup.abort_margin > 0:
            out.append("abort_margin")
        if (sup.engage_gate or sup.hinf_guard) and sup.relock_move > 0:
            out.append("relock_move")
        if sup.hinf_guard and sup.guard_data_s > 0:
            out.append("guard_data_s")
    return tuple(out)


def design_with_thresholds(design, values: dict):
    """The design with ``[supervisor]`` thresholds (:data:`THRESHOLDS` names) replaced."""
    if not values:
        return design
    sup = design.supervisor
    return design_with(design, sup.e1, sup.e2, sup.t_p, None, values)


class RelaxedOps(CasadiOps):
    """:class:`CasadiOps` whose sharpness may be a casadi symbol (so one traced
    model serves every annealing round) and whose ``abs`` is exact (module
    docstring). ``sharpness=None``: the exact casadi set."""

    def __init__(self, sharpness=None):
        super().__init__(None if sharpness is None else 1.0)
        if sharpness is not None:
            self.k = sharpness
            self.name = "casadi-relaxed"

    def abs(self, x):
        return self.ca.fabs(x)

    def lt(self, a, b):
        """The simulator's ``sigmoid(k (b - a))``, evaluated as
        ``(1 + tanh(k (b - a) / 2)) / 2`` (the same function): ``1/(1 + e^x)``
        overflows for the large normalized arguments of the "no window yet"
        value ``e_max = 1e3`` m and its derivative becomes inf/inf = NaN."""
        if self.exact:
            return a < b
        return _sigmoid(self.ca, self.k * (b - a))


def _sigmoid(ca, x):
    """Overflow-safe logistic function."""
    return 0.5 * (1.0 + ca.tanh(0.5 * x))


def check_params(q, h, t_p_min=None):
    """Validate ``q = (e1, e2, t_p)``; raise ValueError with the reason."""
    e1, e2, tp = (float(v) for v in q)
    if not all(math.isfinite(v) for v in (e1, e2, tp)):
        raise ValueError(f"supervisor parameters must be finite, got e1={e1}, e2={e2}, t_p={tp}")
    if not (0 < e1 < e2):
        raise ValueError(f"the hysteresis needs 0 < e1 < e2 (Fig. 10(b)), got e1={e1:g}, e2={e2:g}")
    if tp < 2 * h:
        raise ValueError(f"t_p = {tp:g} s is below two integration steps (2 h = {2 * h:g} s): "
                         "a window must contain at least two steps")
    if t_p_min is not None and tp < t_p_min * (1 - 1e-12):
        raise ValueError(f"t_p = {tp:g} s is below the minimum dwell time {t_p_min:g} s (Sec. 6.2)")
    return e1, e2, tp


def _design_with(design, q, gm=None):
    return design_with(design, *q[:3], gm)


RST_KEYS = ("g1", "P1", "G1", "C1", "P2", "G2", "C2", "D2")     # the G_m-dependent entries of PAR_SHAPES


def _rst_function(family, design, h, squarings):
    """casadi Function ``(g, W, rhs0, b) -> RST entries`` (:data:`RST_KEYS`,
    each column-major, in :data:`PAR_SHAPES` order) of one chunk: the
    Diophantine solve as the linear map of :func:`rst_linear_map` (``W``
    row-major 7x7), ``T = B_m / b``, the controllable-canonical halves and
    their ZOH (:func:`rst_blocks` with casadi ops)."""
    import casadi as ca   # optional and heavy: only the relaxed optimiser needs it

    ops = CasadiOps()
    st = rst_structure(design)
    N = st.n_Ac                                                   # unknowns of the Diophantine system
    g = ca.SX.sym("g", family.n)
    Wv = ca.SX.sym("W", N * N)
    r0 = ca.SX.sym("rhs0", N)
    bs = ca.SX.sym("b")
    Bm, Am = family.polys(g)
    Ao = [float(c) for c in np.atleast_1d(design.G_f.den)]
    W = ca.reshape(Wv, N, N).T                                    # row-major input
    R, S, T = rst_from_map(W, [r0[i] for i in range(N)], bs, Am, Bm, Ao, ops, n=st.n)
    (P1, G1, C1, _), (P2, G2, C2, D2) = rst_blocks(R, S, T, h, ops, squarings)
    vals = {"g1": ca.mtimes(C1, G1), "P1": P1, "G1": G1, "C1": C1, "P2": P2, "G2": G2, "C2": C2, "D2": D2}
    return ca.Function("rst_entries", [g, Wv, r0, bs], [ca.vertcat(*[ca.vec(vals[k]) for k in RST_KEYS])])


def _squarings(theta, design, h):
    """Squarings of the two ZOH exponentials that cover every chunk of the
    schedule (one more than the largest needed; more are harmless)."""
    R, S, T, ok = rst_solve(theta, design)
    out = []
    for num, den in ((T[ok], R[ok]), (-S[ok], R[ok])):
        A, B, _, _ = ccf(num, den)
        n = A.shape[-1]
        M = np.zeros(A.shape[:-2] + (n + 1, n + 1))
        M[..., :n, :n], M[..., :n, n:] = A * h, B * h
        out.append(expm_squarings(M) + 1)
    return tuple(out)


def exact_costs(design, scenarios, K, q, weights, settings=SimSettings(), backend="casadi", *, thresholds=None,
                reference=None, mode="hybrid"):
    """Cost rows of :mod:`workbench.tune.objective` for ``q = (e1, e2, t_p[, *g])``
    (``g``: G_m parameters, :mod:`workbench.design.reference_model`) on
    ``scenarios`` through the exact simulator (the same path as the batch
    job's :func:`~workbench.tune.evaluate.evaluate_task`); ``thresholds``: a dict of
    supervisor thresholds (:data:`THRESHOLDS`) replaced too; ``reference``: H-inf alone's
    rows of the same scenarios (the paired cost of the job)."""
    d = design_with_thresholds(_design_with(design, q, split_point(q)[1]), thresholds or {})
    res = sim.simulate_batch(d, list(scenarios), controller=K, mode=mode, bumpless=True, settings=settings,
                             backend=backend)
    refs = list(reference) if reference is not None else [None] * len(res)
    return [cost_row(r, weights, design.plant.theta, ref) for r, ref in zip(res, refs)]




def split_point(x):
    """``(q, g)``: the supervisor part ``(e1, e2, t_p)`` and the G_m parameters
    (None when ``x`` has only three entries)."""
    x = [float(v) for v in x]
    return tuple(x[:3]), (tuple(x[3:]) if len(x) > 3 else None)


class RelaxedModel:
    """The relaxed closed loop over a batch of scenarios (module docstring).

    Parameters
    ----------
    design : Design
    scenarios : list of :class:`workbench.sim.Scenario` (equal step/duration)
    K : the H-infinity controller (``control.StateSpace``)
    weights : :class:`~workbench.tune.objective.CostWeights`
    q_ref : ``(e1, e2, t_p[, *g])`` of the exact run that fixes the RST
        schedule (default: the design's [supervisor] and G_m); ``g`` are
        G_m parameters (:class:`~workbench.design.reference_model.ReferenceModelFamily`
        through the design's G_m; absent: the design's own Eq. 9).
    tune_G_m : the decision vector also holds ``g`` (module docstring)
    exact : trace with exact casadi operations (for the k -> inf check)
    parallel : scenarios evaluated by casadi ``map`` with this many threads

    Attributes
    ----------
    J : casadi Function ``(z, k) -> mean relaxed cost`` with
        ``z = (log e1, log e2, log t_p[, g])``; ``JG`` returns ``(J, dJ/dz)``.
    family, g_ref, nz, build_seconds, ref_status, dropped
    """

    def __init__(self, design, scenarios, K, weights: CostWeights, *, q_ref=None, tune_G_m=False,
                 settings=SimSettings(), exact=False, parallel=None, thresholds=(), thr_ref=None, reference=None,
                 window="sigmoid", engage_width=None):
        import casadi as ca   # optional and heavy: only the relaxed optimiser needs it

        t0 = time.perf_counter()
        scs = list(scenarios)
        if not scs:
            raise ScenarioError("the relaxed model needs at least one scenario")
        h, N = scs[0].step_s, scs[0].n_steps
        if any(s.step_s != h or s.n_steps != N for s in scs):
            raise ScenarioError("a relaxed batch needs scenarios of equal step_s and duration_s")
        sup = design.supervisor
        q_ref, gm_ref = split_point(q_ref or (sup.e1, sup.e2, sup.t_p))
        check_params(q_ref, h)
        if abs(q_ref[2] / h - round(q_ref[2] / h)) > 1e-6:
            raise ValueError(f"q_ref t_p = {q_ref[2]} s must be a multiple of the step {h} s (exact run)")
        self.family = ReferenceModelFamily.from_tf(design.mrac.G_m)
        if gm_ref is not None and len(gm_ref) != self.family.n:
            raise ValueError(f"q_ref: expected {self.family.n} G_m parameters ({', '.join(self.family.names)}), "
                             f"got {len(gm_ref)}")
        self.tune_G_m = bool(tune_G_m)
        self.g_ref = tuple(gm_ref) if gm_ref is not None else tuple(self.family.paper)
        self.design, self.h, self.N, self.weights, self.settings, self.K = design, h, N, weights, settings, K
        self.q_ref = q_ref + (tuple(gm_ref) if gm_ref is not None else ())
        self.thresholds = tuple(thresholds)
        bad = [t for t in self.thresholds if t not in THRESHOLDS]
        if bad:
            raise ValueError(f"unknown supervisor thresholds {bad}; expected some of {sorted(THRESHOLDS)}")
        if window not in ("sigmoid", "gauss"):
            raise ValueError(f"window must be 'sigmoid' or 'gauss', got {window!r}")
        self.window = window
        if engage_width is not None and not (engage_width > 0 and math.isfinite(engage_width)):
            raise ValueError(f"engage_width must be None or a positive number (log units), got {engage_width!r}")
        self.engage_width = None if engage_width is None else float(engage_width)
        thr_ref = tuple(float(getattr(design.supervisor, t)) for t in self.thresholds) if thr_ref is None \
            else tuple(float(v) for v in thr_ref)
        if len(thr_ref) != len(self.thresholds) or not all(v > 0 and math.isfinite(v) for v in thr_ref):
            raise ValueError(f"thr_ref: expected {len(self.thresholds)} positive values ({', '.join(self.thresholds)}), "
                             f"got {thr_ref}")
        self.thr_ref = thr_ref
        dref = design_with_thresholds(_design_with(design, q_ref, gm_ref), dict(zip(self.thresholds, thr_ref)))
        res = run_batch(dref, scs, K, mode="hybrid", bumpless=True, settings=settings, backend="casadi")
        self.ref_status = list(res.status)
        keep = [i for i, st in enumerate(res.status) if st == OK]
        self.dropped = [scs[i].name for i in range(len(scs)) if i not in keep]
        if not keep:
            raise ScenarioError("every scenario diverged at the reference point; no relaxed model")
        if reference is not None and len(reference) != len(scs):
            raise ValueError(f"reference: expected one H-inf alone row per scenario ({len(scs)}), got {len(reference)}")
        self.reference = [reference[i] for i in keep] if reference is not None else None
        scs = [scs[i] for i in keep]
        self.scenarios = scs
        L = res.loop
        self.L = L
        sch = res.schedule
        bounds = np.asarray(sch.bounds)
        nch = len(sch.params)                                 # every chunk ran (a kept scenario lived)
        chunk_of = np.repeat(np.arange(nch), np.diff(bounds[:nch + 1]).astype(int))     # (N,)
        Bn = len(scs)
        npar = sum(r * c for _, (r, c) in loop_par_shapes(L))     # xp: n + a truth plant's order
        # per chunk and kept scenario: the packed parameters of the exact run and the true plant
        packed = {}
        Pch = np.zeros((Bn, npar, nch))
        for c, Pc in enumerate(sch.params):
            if id(Pc) not in packed:
                packed[id(Pc)] = np.stack([pack_params(Pc, b) for b in keep], axis=1)      # (npar, Bn)
            Pch[:, :, c] = packed[id(Pc)].T
        TH = np.stack([np.asarray(sch.theta_plant)[chunk_of][:, b, :] for b in keep])   # (Bn, N, 3)
        if L.model_plant:
            # a [plant.model]: the true plant's physical parameters as the quantities the loop reports
            # in a1_hat, a2_hat, b_hat (c_1, c_2, B_p(0); workbench.sim.plant.PlantClass.physical)
            TH = np.stack([np.stack(L.pclass.physical(list(L.pclass.coefficients(t).T)), axis=1) for t in TH])
        # exogenous rows (win_end is recomputed from t_p inside the model)
        ex = [exogenous(s, q_ref[2]) for s in scs]
        tick = np.zeros(N)
        tick[::L.m_K] = 1.0
        Xs = []
        for e in ex:
            rows = [e[k] if k != "tick" else tick for k in EXO_NAMES]
            rows.append(np.arange(N, dtype=float))             # step index i
            Xs.append(np.stack(rows))
        theta0 = np.array([s.theta0 if s.theta0 is not None else design.plant.theta for s in scs], float)
        theta0 = L.pclass.coefficients(theta0)     # the estimator's coefficients (as the engine; the paper's: itself)
        s0d = L.initial_state(theta0)
        S0 = np.concatenate([s0d[k] for k in L.sizes], axis=0)                  # (ns, B)
        t = np.arange(N) * h
        masks = []
        for s in scs:
            w = s.window
            masks.append(((t >= w[0]) & (t <= w[1])).astype(float))
        self._data = dict(S0=S0, X=np.concatenate(Xs, axis=1), TH=TH, masks=np.array(masks))
        # -- the traced step -------------------------------------------------
        ns = S0.shape[0]
        Ssym = ca.SX.sym("s", ns)
        Xsym = ca.SX.sym("x", len(EXO_NAMES) + 1)
        Psym = ca.SX.sym("p", npar)
        Q = ca.SX.sym("q", 3)            # e1, e2, t_p (linear units)
        Tsym = ca.SX.sym("thr", len(self.thresholds))   # supervisor thresholds ([supervisor] units)
        ksym = ca.SX.sym("k")
        wsym = ca.SX.sym("w_e")          # supervisor relaxation width (m)
        kwsym = ca.SX.sym("k_w")         # window-end sharpness
        ops = RelaxedOps(None if exact else ksym)
        s, i = {}, 0
        for kname, n in L.sizes.items():
            s[kname] = Ssym[i:i + n]
            i += n
        x = {kname: Xsym[j] for j, kname in enumerate(EXO_NAMES)}
        idx = Xsym[len(EXO_NAMES)]
        c_i = ca.cos(2 * math.pi * (idx + 1) * h / Q[2])
        c_s = ca.cos(math.pi * h / Q[2])
        v = (c_i - c_s) / (1 - c_s)
        if exact:
            x["win_end"] = ca.if_else(v > 0, 1.0, 0.0)
        elif window == "gauss":
            # signed distance d of the step's end time from the nearest multiple of t_p (atan2: smooth
            # everywhere but half a window away, where the pulse is 0), the pulse exp(-(k_w d / h)^2 / 2):
            # its neighbours carry weight, so moving a window end moves weight between steps (a t_p
            # gradient at every t_p, also on the step grid where the sigmoid pulse's is ~0)
            ang = 2 * math.pi * (idx + 1) * h / Q[2]
            d = ca.atan2(ca.sin(ang), ca.cos(ang)) * Q[2] / (2 * math.pi)
            x["win_end"] = ca.exp(-0.5 * (kwsym * d / h) ** 2)
        else:
            x["win_end"] = _sigmoid(ca, kwsym * v)
        P, i = {}, 0
        for kname, (r, c) in loop_par_shapes(L):
            P[kname] = ca.reshape(Psym[i:i + r * c], r, c)
            i += r * c
        Ls = copy.copy(L)
        # e_scale only sets the units of the supervisor's relaxation (it cancels
        # in the exact operations): e_scale = w_e k makes its width w_e metres
        Ls.sup = dict(L.sup, e1=Q[0], e2=Q[1]) if exact else dict(L.sup, e1=Q[0], e2=Q[1], e_scale=wsym * ksym)
        for j, tname in enumerate(self.thresholds):
            attr, key, fn = THRESHOLDS[tname]
            if not hasattr(L, attr):
                raise ValueError(f"threshold {tname}: the design's supervisor does not run the option that uses it")
            setattr(Ls, attr, dict(getattr(Ls, attr), **{key: fn(Tsym[j])}))
            if key in _ON_FLAGS:     # the option's on/off test cannot read a symbolic threshold
                Ls.guard_p = dict(Ls.guard_p, **{_ON_FLAGS[key]: True})
            if attr == "guard_p" or not hasattr(L, "guard_p"):
                continue
            # the guard's dict copies the monitor's entries (Loop): keep the two the same
            Ls.guard_p = dict(Ls.guard_p, **{key: fn(Tsym[j])}) if key in L.guard_p else Ls.guard_p
        sn, out = loop_step(Ls, s, x, P, ops)
        # Eq. 19's rows held at most E_HELD_RATIO x e2 (see the module docstring: the "no window yet"
        # and fault values 1e3 m, blended by a window-end pulse whose peak is below 1 off the step
        # grid, left e_max >> e2 for windows): every use of them is a comparison with e1, e2 (or
        # with POISON / 2 on the step a fault poisons, before this clip), so for the 0/1 functions
        # the clip changes nothing
        for kname in ("run", "e_max"):
            sn[kname] = ca.fmin(sn[kname], E_HELD_RATIO * Q[1])
        Sn = ca.vertcat(*[sn[kname] for kname in L.sizes])
        Y = ca.vertcat(*[out[kname] for kname in Y_NAMES], out["u_A"])
        self.step = ca.Function("relaxed_step", [Ssym, Xsym, Psym, Q, ca.vertcat(ksym, wsym, kwsym), Tsym], [Sn, Y])
        roll = self.step.mapaccum("roll", N)
        # -- the objective over the batch (MX) --------------------------------
        ng = self.family.n if self.tune_G_m else 0
        self.ng, self.nt = ng, len(self.thresholds)
        self.nz = 3 + ng + self.nt
        z = ca.MX.sym("z", self.nz)
        kv = ca.MX.sym("kv", 3)          # (k, w_e, k_w): the relaxation's sharpness
        k = kv[0]
        q = ca.exp(z[:3])
        X_all = ca.DM(self._data["X"])
        Pblocks = [ca.DM(Pch[b][:, chunk_of]) for b in range(Bn)]                # (npar, N) each
        if self.tune_G_m:
            Pblocks = self._gm_parameters(z[3:3 + ng], sch, keep, chunk_of, dref, Pblocks)
        thr = ca.exp(z[3 + ng:]) if self.nt else ca.DM.zeros(0, 1)
        if L.engage is not None and "engage_margin" in self.thresholds:
            Pblocks = self._engage_pay(Pblocks, Pch, sch, keep, chunk_of,
                                       thr[self.thresholds.index("engage_margin")], k, exact)
        costs = []
        rollB = roll.map(Bn, "thread", int(parallel or min(Bn, 8))) if Bn > 1 else roll
        Xb = ca.horzcat(*[X_all[:, b * N:(b + 1) * N] for b in range(Bn)])
        Pb = ca.horzcat(*Pblocks)
        Sall, Yall = rollB(ca.DM(S0), Xb, Pb, q, kv, thr)
        u_sat = float(weights.saturation_v)
        kk = 1e6 if exact else k
        for b in range(Bn):
            Yb = Yall[:, b * N:(b + 1) * N]
            u, sig, xdd, zdd = Yb[0, :], Yb[1, :], Yb[2, :], Yb[3, :]
            m = ca.DM(self._data["masks"][b]).T
            rms = ca.sqrt(ca.sum2(m * xdd ** 2)) / ca.sqrt(ca.sum2(m * zdd ** 2))
            dus = u[:, 1:] - u[:, :-1]                                              # du_i, i = 1..N-1
            eps = 1e-30 if exact else 1e-12
            d2 = ca.sqrt((dus[:, 1:] - dus[:, :-1]) ** 2 + eps)                     # |d2u_m|, m = 2..N-1
            dsig = ca.fabs(sig[:, 1:] - sig[:, :-1])                                # switch indicator at i
            # control_bumps (the objective's bump term): max |d2u_m| over m = k-2..k+2, m >= 2,
            # at a switch step k = i + 1; dp's index j holds m = j - 1
            dp = ca.horzcat(ca.DM.zeros(1, 3), d2, ca.DM.zeros(1, 2))
            n1 = N - 1
            M = dp[:, 0:n1]
            for j in range(1, 5):
                M = ca.fmax(M, dp[:, j:j + n1])
            if not exact:      # log-sum-exp maximum, shifted by the exact one (no overflow)
                M = M + ca.log(sum(ca.exp(kk * (dp[:, j:j + n1] - M)) for j in range(5))) / kk
            bump = ca.sum2(dsig * M) / u_sat
            th_true = self._data["TH"][b]                                   # (N, 3)
            rel = [ca.fabs(Yb[4 + j, :] - ca.DM(th_true[:, j]).T) / ca.DM(np.abs(th_true[:, j])).T
                   for j in range(3)]
            r = ca.fmax(ca.fmax(rel[0], rel[1]), rel[2])
            tol = weights.convergence_tol
            conv = ca.if_else(r <= tol, 1.0, 0.0) if exact else _sigmoid(ca, kk * (tol - r) / tol)
            sg, cv = sig[:, :n1], conv[:, :n1]
            wrong = ca.sum2(sg * (1 - cv) + (1 - sg) * cv) / n1
            costs.append(ca.vertcat(rms, bump, wrong, *self._paired_terms(ca, b, rms, Yb, exact, kk)))
        C = ca.horzcat(*costs)                                               # (7, B)
        tot = C[3, :] + weights.bump_weight * C[1, :] + weights.wrong_controller_weight * C[2, :] \
            + weights.stroke_weight * C[4, :] + weights.saturation_weight * C[5, :] + weights.effort_weight * C[6, :]
        tot = ca.fmin(tot, float(weights.failure_cost))      # objective.cost's cap (a.e. differentiable)
        Jm = ca.sum2(tot) / Bn
        self.z, self.kmx, self.Jexpr = z, kv, Jm
        self.J = ca.Function("J", [z, kv], [Jm])
        self.parts = ca.Function("parts", [z, kv], [C, tot])
        self.JG = ca.Function("JG", [z, kv], [Jm, ca.gradient(Jm, z)])
        # the traced outputs (Y_NAMES, then u_A) of every kept scenario side by side: the
        # relaxed loop's decisions set against the exact run's (diagnosis, tests)
        self.Y = ca.Function("Y", [z, kv], [Yall])
        self.S = ca.Function("S", [z, kv], [Sall])       # the state after each step (rows: Loop.sizes order)
        self.build_seconds = time.perf_counter() - t0

    def _paired_terms(self, ca, b, rms, Yb, exact, k):
        """``(isolation, stroke_term, saturation_term, effort_term)`` of
        :func:`workbench.tune.objective.cost` against H-inf alone's row of scenario ``b``
        (all but the isolation 0 and the isolation the RMS ratio without a reference).
        Relaxed: the stroke's maximum a log-sum-exp (sharpness 1/(1 um): over ``N`` steps it
        overshoots by at most ``log(N)`` um), the saturated time a sum of
        ``sigmoid(k (|u_A| - u_sat))`` steps, each ``max(0, .)`` a softplus of sharpness
        :data:`TERM_SHARPNESS` applied to the term itself (so its bias at 0, ``log 2 / 1e4``,
        is in cost units: with the weights 5, 5, 0.2 at most 8e-4 in all)."""
        if self.reference is None:
            return rms, 0.0, 0.0, 0.0
        ref = self.reference[b]
        w, h = self.weights, self.h

        def num(key):
            v = ref.get(key)
            return float(v) if v is not None and math.isfinite(float(v)) else math.nan

        def pos(x):                                      # max(0, x)
            kt = TERM_SHARPNESS
            return ca.fmax(x, 0.0) if exact else ca.fmax(x, 0.0) + ca.log1p(ca.exp(-kt * ca.fabs(x))) / kt

        rms_h = num("rms_ratio")
        ok = ref.get("status", OK) == OK and math.isfinite(rms_h) and rms_h > 0
        iso = rms / (rms_h if ok else 1.0)
        u, xr, uA = Yb[0, :], Yb[7, :], Yb[8, :]
        out = [iso]
        ax = ca.fabs(xr)
        M = ca.mmax(ax)
        stroke = M if exact else M + ca.log(ca.sum2(ca.exp((ax - M) * 1e6))) / 1e6
        sat_ind = (ca.fabs(uA) >= w.saturation_v * (1 - 1e-12)) if exact else \
            _sigmoid(ca, k * (ca.fabs(uA) - w.saturation_v))
        sat = h * ca.sum2(sat_ind)
        eff = ca.sqrt(ca.sum2(u * u) / self.N)
        T = self.N * h
        s_h, t_h, e_h = num("stroke_m"), num("saturation_s"), num("effort_rms_v")
        out.append(pos((stroke - s_h) / w.stroke_limit_m) if math.isfinite(s_h) else 0.0)
        out.append(pos((sat - t_h) / T) if math.isfinite(t_h) else 0.0)
        out.append(pos(eff / e_h - 1.0) if math.isfinite(e_h) and e_h > 0 else 0.0)
        return out

    def _engage_pay(self, Pblocks, Pch, sch, keep, chunk_of, margin, k, exact):
        """The engagement test of ``[supervisor] engage_check`` in the margin: each chunk's
        ``pay`` row replaced by ``lt(worst, engage_margin)``, ``worst`` the test's largest
        predicted ratio rho_RST / rho_Hinf on the estimate's segment recorded by the exact run
        (:attr:`~workbench.sim.batch_result.RunSchedule.engage_worst`) and the smooth ``lt`` of the
        simulator's set, ``sigmoid(k (margin - worst))``. Exact at the reference margin: the
        recorded ``pay`` is ``worst < margin_ref`` (checked here). Relaxed, the comparison is the
        simulator's ``lt`` of sharpness ``k`` (the default), or with ``engage_width`` a wider
        ``sigmoid(log(margin / worst) / engage_width)`` (log units). Measured on the job's first four
        training scenarios (benchmarks/results/tune_ipopt.md): the exact cost falls by ~0.1 per unit
        log margin; the sharp comparison flips no recorded ratio (gradient ~0, cost equal to the
        exact one), the wide one blends engagements in part and its gradient is noise (+137,
        -0.42, +2.9 at widths 0.02, 0.05, 0.1). ``worst`` itself is held at the
        exact run's (the estimates and the RST it tests are the frozen schedule's, like the RST
        re-solves: zero order in G_m)."""
        import casadi as ca   # optional and heavy: only the relaxed optimiser needs it

        W = np.asarray(sch.engage_worst, float)                      # (nch, B_all)
        if W.shape[0] != len(sch.params):
            raise ScenarioError("internal: the exact run recorded no engage_check ratio per chunk")
        shapes = loop_par_shapes(self.L)
        off = dict(zip([k for k, _ in shapes], np.cumsum([0] + [r * c for _, (r, c) in shapes])))
        i_pay = int(off["pay"])
        ref_margin = float(self.L.engage.margin)
        out = []
        for bi, b in enumerate(keep):
            w_row = W[chunk_of, b]
            if not np.array_equal(Pch[bi][i_pay, chunk_of] > 0.5, w_row < ref_margin):
                raise ScenarioError("internal: the recorded engage_check ratios do not give the run's pay")
            wf = ca.DM(np.where(np.isfinite(w_row) & (w_row > 0), w_row, 1.0e6)).T   # inf (no test yet): never passes
            if exact:
                soft = ca.if_else(wf < margin, 1.0, 0.0)
            elif self.engage_width is None:           # the simulator's comparison, sharpness k
                soft = _sigmoid(ca, k * (margin - wf))
            else:
                soft = _sigmoid(ca, (ca.log(margin) - ca.log(wf)) / self.engage_width)
            E = ca.DM.zeros(Pblocks[bi].shape[0], 1)
            E[i_pay] = 1.0
            sel = ca.DM.ones(Pblocks[bi].shape[0], 1) - E
            out.append(ca.times(Pblocks[bi], ca.repmat(sel, 1, self.N)) + ca.mtimes(E, soft))
        return out

    def _gm_parameters(self, g, sch, keep, chunk_of, dref, Pblocks):
        """Per-step parameter blocks ``P_exact + E (F(g) - F(g_ref))`` (module
        docstring): ``F`` evaluated once per distinct RST estimate of each
        scenario, spread over that estimate's steps by a 0/1 matrix."""
        import casadi as ca   # optional and heavy: only the relaxed optimiser needs it

        th_rst = np.asarray(sch.theta_rst)                      # (nch, B_all, 3)
        cols, col_of = [], []                                      # distinct estimates; per scenario, per chunk
        for b in keep:
            seen, ci = {}, []
            for c in range(th_rst.shape[0]):
                key = tuple(th_rst[c, b])
                if key not in seen:
                    seen[key] = len(cols)
                    cols.append(th_rst[c, b])
                ci.append(seen[key])
            col_of.append(np.asarray(ci))
        theta = np.array(cols)
        W, rhs0, bb, ok = rst_linear_map(theta, self.design)
        if not ok.all():
            raise ScenarioError("internal: an RST estimate of the schedule fails the Diophantine guard")
        F = _rst_function(self.family, self.design, self.h, _squarings(theta, dref, self.h))
        Fm = F.map(len(cols))
        data = (ca.DM(W.reshape(len(cols), W.shape[1] * W.shape[2]).T), ca.DM(rhs0.T), ca.DM(bb).T)
        dF = Fm(g, *data) - Fm(ca.DM(self.g_ref), *data)             # (n_rst, ncols); exactly 0 at g_ref
        offs, i = {}, 0
        for kname, (r, c) in loop_par_shapes(self.L):
            offs[kname] = (i, r * c)
            i += r * c
        rows = np.concatenate([np.arange(offs[k][0], offs[k][0] + offs[k][1]) for k in RST_KEYS])
        npar = i
        E = ca.DM.zeros(npar, len(rows))
        for j, r in enumerate(rows):
            E[int(r), j] = 1.0
        out = []
        for bi in range(len(keep)):
            cidx = col_of[bi][chunk_of]                                # (N,) distinct-estimate index per step
            Sel = ca.DM.triplet(cidx.tolist(), list(range(self.N)), ca.DM.ones(self.N), len(cols), self.N)
            out.append(Pblocks[bi] + ca.mtimes(E, ca.mtimes(dF, Sel)))
        self.gm_columns = len(cols)
        return out

    # -- convenience --------------------------------------------------------
    def to_z(self, x):
        """Decision vector of a point ``(e1, e2, t_p[, *g][, *thresholds])`` (``g`` defaults to
        the reference G_m when the model tunes G_m, the thresholds to ``thr_ref`` when the
        point stops before them)."""
        x = [float(v) for v in x]
        ng = self.family.n if self.tune_G_m else 0
        if self.nt and len(x) == 3 + ng + self.nt:
            x, thr = x[:3 + ng], x[3 + ng:]
        else:
            thr = list(self.thr_ref)
        q, g = split_point(x)
        z = list(np.log(q))
        if self.tune_G_m:
            z += list(g if g is not None else self.g_ref)
        return np.asarray(z + list(np.log(thr)), float)

    def from_z(self, z):
        """The point ``(e1, e2, t_p[, *g][, *thresholds])`` of a decision vector."""
        z = np.asarray(z, float).ravel()
        ng = self.nz - 3 - self.nt
        return ([float(v) for v in np.exp(z[:3])] + [float(v) for v in z[3:3 + ng]]
                + [float(v) for v in np.exp(z[3 + ng:])])

    def sharpness(self, k=100.0, w_e=None, k_w=None):
        """The relaxation vector ``(k, w_e, k_w)``: ``k`` of the simulator's
        smooth operations (per volt for the actuator; the LSE freeze), the
        supervisor's width ``w_e`` in metres (default ``DEFAULT_WE_K / k``) and
        the window-end sharpness ``k_w`` (default ``k / 25``; with ``window="gauss"``
        the inverse of the pulse's width in steps, default ``1 / GAUSS_WIDTH_STEPS``)."""
        kw_default = 1.0 / GAUSS_WIDTH_STEPS if getattr(self, "window", "sigmoid") == "gauss" \
            else WINDOW_SHARPNESS_RATIO * k
        return [float(k), float(DEFAULT_WE_K / k if w_e is None else w_e),
                float(kw_default if k_w is None else k_w)]

    def value(self, q, k=100.0, **kw):
        """Mean relaxed cost at ``q = (e1, e2, t_p[, *g])``."""
        check_params(q[:3], self.h)
        return float(self.J(self.to_z(q), self.sharpness(k, **kw)))

    def value_and_grad(self, q, k=100.0, **kw):
        """(J, dJ/dz) at ``q`` (``z = (log e1, log e2, log t_p[, g])``)."""
        check_params(q[:3], self.h)
        J, g = self.JG(self.to_z(q), self.sharpness(k, **kw))
        return float(J), np.asarray(g, float).ravel()

    def breakdown(self, q, k=100.0, **kw):
        """Per-scenario (rms, bump, wrong_fraction) rows and costs."""
        C, tot = self.parts(self.to_z(q), self.sharpness(k, **kw))
        C = np.asarray(C)
        return [dict(rms_ratio=float(C[0, b]), bump=float(C[1, b]), wrong_fraction=float(C[2, b]),
                     isolation=float(C[3, b]), stroke_term=float(C[4, b]), saturation_term=float(C[5, b]),
                     effort_term=float(C[6, b]), cost=float(np.asarray(tot)[0, b])) for b in range(C.shape[1])]
