"""A differentiable (smoothly relaxed) casadi model of the hybrid loop over a
training batch, in the supervisor parameters ``q = (e1, e2, t_p)`` (Sec. 6.1,
Eq. 19, Fig. 10).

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
  the exact indicator equals the simulator's ``win_end`` row;
* objective pieces: the switch indicator is ``|sigma_i - sigma_{i-1}|``
  (exact for 0/1 sigma), the bump of one switch is a log-sum-exp maximum
  (sharpness ``k`` per volt) of ``|du|`` over the +-2 steps of
  :func:`workbench.sim.metrics.control_jumps`, and "converged" is
  ``sigmoid(k (tol - r) / tol)`` with ``r = max_i |theta_hat_i - theta_i| /
  |theta_i|``. The per-scenario cap at ``failure_cost`` is kept exact
  (``fmin``). The relaxed ``|du|`` is ``sqrt(du^2 + 1e-12)``.

Supervisor units: the model sets the supervisor's ``e_scale`` (which cancels
in the exact operations) to ``w_e k`` so that the hysteresis comparisons and
the running maximum have a width of ``w_e`` metres, independent of ``k`` for
the actuator (volts): default ``w_e = 5e-4 / k`` (``k = 100``: 5e-6 m, e1/4).

Frozen RST schedule (what is NOT differentiated)
-----------------------------------------------
The simulator re-solves the RST controller outside the step (numpy
:func:`~workbench.sim.mrac.rst_solve` and the ZOH of
:func:`~workbench.sim.mrac.rst_blocks`, every ``rst_period_s``). These are not
casadi-traceable, so the model takes the per-chunk RST (and plant-jump)
parameters from an EXACT run at a reference point ``q_ref`` and holds them
fixed (``schedule``): ``theta_hat`` is still simulated (and differentiated)
inside the model, only the RST coefficients it would produce are frozen.
:mod:`workbench.tune.optimize` refreshes the schedule at each new optimum
(an outer fixed-point iteration). At ``q = q_ref`` with exact operations the
model reproduces the exact simulator (tested). For the same reason the
reference model ``G_m`` (an input of the Diophantine solve) is NOT tuned
here.
"""

from __future__ import annotations

import copy
import math
import time

import numpy as np

from ..errors import ScenarioError
from ..sim.compiled import PAR_SHAPES, pack_params
from ..sim.engine import EXO_NAMES, Loop, SimSettings, _jump_schedule, chunk_bounds, loop_step, run_batch
from ..sim.mrac import rst_blocks, rst_solve
from ..sim.ops import CasadiOps
from ..sim.scenario import exogenous
from .objective import CostWeights

__all__ = ["RelaxedOps", "RelaxedModel", "check_params", "exact_costs", "Y_NAMES"]

Y_NAMES = ("u", "sigma", "xdd", "zdd", "a1_hat", "a2_hat", "b_hat")
WINDOW_SHARPNESS_RATIO = 0.04     # k_w = k / 25 (module docstring)
DEFAULT_WE_K = 5.0e-4             # supervisor width w_e = 5e-4 / k metres (k = 100: 5e-6 m = e1 / 4)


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


def _design_with(design, q):
    from .evaluate import design_with

    return design_with(design, *q)


def _schedule(design, scs, L, res, settings):
    """Per-step packed RST/plant parameters (B, npar, N) and the true theta
    (B, N, 3), reproducing :func:`run_batch`'s chunk loop from an exact run's
    estimates (the re-solve rule, the guard and the jump schedule)."""
    h, N, Bn = L.h, scs[0].n_steps, len(scs)
    theta_nom = np.array(design.plant.theta)
    theta_plant = np.tile(theta_nom, (Bn, 1))
    theta0 = np.array([s.theta0 if s.theta0 is not None else theta_nom for s in scs], float)
    bounds = chunk_bounds(N, L.n_rst)
    sched = [_jump_schedule(sc, design, bounds, h) for sc in scs]
    R, S, T, ok = rst_solve(theta0, design)
    R0, S0, T0, _ = rst_solve(theta_nom, design)
    for arr, a0 in ((R, R0), (S, S0), (T, T0)):
        arr[~ok] = a0[0]
    blocks = rst_blocks(R, S, T, h)
    cur = [R, S, T]
    o = res["out"]
    th_all = np.stack([o["a1_hat"], o["a2_hat"], o["b_hat"]], axis=2)        # (B, N, 3)
    npar = sum(r * c for _, (r, c) in PAR_SHAPES)
    Pk = np.zeros((Bn, npar, N))
    TH = np.zeros((Bn, N, 3))
    P = None
    for c in range(len(bounds) - 1):
        k0, k1 = int(bounds[c]), int(bounds[c + 1])
        for b in range(Bn):
            for (cj, th) in sched[b]:
                if cj == c:
                    theta_plant[b] = th
        jumped = any(cj == c for sch in sched for (cj, _) in sch)
        th_hat = th_all[:, k0, :]
        changed = c > 0 and (np.max(np.abs(th_hat - th_solved) / np.abs(np.array(L.theta_s)))
                             > settings.rst_rel_change)
        if c == 0:
            th_solved = theta0.copy()
        if changed:
            th_solved = th_hat.copy()
            R, S, T, ok = rst_solve(th_hat, design)
            for i, arr in enumerate((R, S, T)):
                arr[~ok] = cur[i][~ok]
            cur = [R, S, T]
            blocks = rst_blocks(R, S, T, h)
        if c == 0 or changed or jumped:
            P = L.params(theta_plant, blocks, ok)
            packed = np.stack([pack_params(P, b) for b in range(Bn)])          # (B, npar)
        Pk[:, :, k0:k1] = packed[:, :, None]
        TH[:, k0:k1, :] = theta_plant[:, None, :]
    return Pk, TH


def exact_costs(design, scenarios, K, q, weights, settings=SimSettings(), backend="casadi"):
    """Cost rows of :mod:`workbench.tune.objective` for ``q`` on ``scenarios``
    through the exact simulator (the same path as the batch job's
    :func:`~workbench.tune.evaluate.evaluate_task`)."""
    from .. import sim
    from .evaluate import _row

    res = sim.simulate_batch(_design_with(design, q), list(scenarios), controller=K, mode="hybrid",
                             bumpless=True, settings=settings, backend=backend)
    return [_row(r, weights, design.plant.theta) for r in res]


class RelaxedModel:
    """The relaxed closed loop over a batch of scenarios (module docstring).

    Parameters
    ----------
    design : Design
    scenarios : list of :class:`workbench.sim.Scenario` (equal step/duration)
    K : the H-infinity controller (``control.StateSpace``)
    weights : :class:`~workbench.tune.objective.CostWeights`
    q_ref : (e1, e2, t_p) of the exact run that fixes the RST schedule
        (default: the design's [supervisor]).
    exact : trace with exact casadi operations (for the k -> inf check)
    parallel : scenarios evaluated by casadi ``map`` with this many threads

    Attributes
    ----------
    J : casadi Function ``(z, k) -> mean relaxed cost`` with
        ``z = log(e1, e2, t_p)``; ``JG`` returns ``(J, dJ/dz)``.
    build_seconds, ref_status, dropped
    """

    def __init__(self, design, scenarios, K, weights: CostWeights, *, q_ref=None, settings=SimSettings(),
                 exact=False, parallel=None):
        import casadi as ca

        t0 = time.perf_counter()
        scs = list(scenarios)
        if not scs:
            raise ScenarioError("the relaxed model needs at least one scenario")
        h, N = scs[0].step_s, scs[0].n_steps
        if any(s.step_s != h or s.n_steps != N for s in scs):
            raise ScenarioError("a relaxed batch needs scenarios of equal step_s and duration_s")
        sup = design.supervisor
        q_ref = tuple(float(v) for v in (q_ref or (sup.e1, sup.e2, sup.t_p)))
        check_params(q_ref, h)
        if abs(q_ref[2] / h - round(q_ref[2] / h)) > 1e-6:
            raise ValueError(f"q_ref t_p = {q_ref[2]} s must be a multiple of the step {h} s (exact run)")
        self.design, self.h, self.N, self.weights, self.settings, self.K = design, h, N, weights, settings, K
        self.q_ref = q_ref
        dref = _design_with(design, q_ref)
        res = run_batch(dref, scs, K, mode="hybrid", bumpless=True, settings=settings, backend="casadi")
        self.ref_status = list(res["status"])
        keep = [i for i, st in enumerate(res["status"]) if st == "ok"]
        self.dropped = [scs[i].name for i in range(len(scs)) if i not in keep]
        if not keep:
            raise ScenarioError("every scenario diverged at the reference point; no relaxed model")
        res = {"out": {k: v[keep] for k, v in res["out"].items()}, "loop": res["loop"]}
        scs = [scs[i] for i in keep]
        self.scenarios = scs
        L = res["loop"]
        self.L = L
        Pk, TH = _schedule(design, scs, L, res, settings)
        Bn = len(scs)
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
        s0d = L.initial_state(theta0)
        S0 = np.concatenate([s0d[k] for k in L.sizes], axis=0)                  # (ns, B)
        t = np.arange(N) * h
        masks = []
        for s in scs:
            w = s.window
            masks.append(((t >= w[0]) & (t <= w[1])).astype(float))
        self._data = dict(S0=S0, X=np.concatenate(Xs, axis=1), P=np.concatenate(list(Pk), axis=1),
                          TH=TH, masks=np.array(masks))
        # -- the traced step -------------------------------------------------
        ns = S0.shape[0]
        Ssym = ca.SX.sym("s", ns)
        Xsym = ca.SX.sym("x", len(EXO_NAMES) + 1)
        npar = Pk.shape[1]
        Psym = ca.SX.sym("p", npar)
        Q = ca.SX.sym("q", 3)            # e1, e2, t_p (linear units)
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
        x["win_end"] = ca.if_else(v > 0, 1.0, 0.0) if exact else \
            _sigmoid(ca, kwsym * v)
        P, i = {}, 0
        for kname, (r, c) in PAR_SHAPES:
            P[kname] = ca.reshape(Psym[i:i + r * c], r, c)
            i += r * c
        Ls = copy.copy(L)
        # e_scale only sets the units of the supervisor's relaxation (it cancels
        # in the exact operations): e_scale = w_e k makes its width w_e metres
        Ls.sup = dict(L.sup, e1=Q[0], e2=Q[1]) if exact else dict(L.sup, e1=Q[0], e2=Q[1], e_scale=wsym * ksym)
        sn, out = loop_step(Ls, s, x, P, ops)
        Sn = ca.vertcat(*[sn[kname] for kname in L.sizes])
        Y = ca.vertcat(*[out[kname] for kname in Y_NAMES])
        self.step = ca.Function("relaxed_step", [Ssym, Xsym, Psym, Q, ca.vertcat(ksym, wsym, kwsym)], [Sn, Y])
        roll = self.step.mapaccum("roll", N)
        # -- the objective over the batch (MX) --------------------------------
        z = ca.MX.sym("z", 3)
        kv = ca.MX.sym("kv", 3)          # (k, w_e, k_w): the relaxation's sharpness
        k = kv[0]
        q = ca.exp(z)
        X_all = ca.DM(self._data["X"])
        P_all = ca.DM(self._data["P"])
        costs = []
        rollB = roll.map(Bn, "thread", int(parallel or min(Bn, 8))) if Bn > 1 else roll
        Xb = ca.horzcat(*[X_all[:, b * N:(b + 1) * N] for b in range(Bn)])
        Pb = ca.horzcat(*[P_all[:, b * N:(b + 1) * N] for b in range(Bn)])
        _, Yall = rollB(ca.DM(S0), Xb, Pb, q, kv)
        u_sat = float(weights.saturation_v)
        kk = 1e6 if exact else k
        for b in range(Bn):
            Yb = Yall[:, b * N:(b + 1) * N]
            u, sig, xdd, zdd = Yb[0, :], Yb[1, :], Yb[2, :], Yb[3, :]
            m = ca.DM(self._data["masks"][b]).T
            rms = ca.sqrt(ca.sum2(m * xdd ** 2)) / ca.sqrt(ca.sum2(m * zdd ** 2))
            du = ca.sqrt((u[:, 1:] - u[:, :-1]) ** 2 + 1e-12)                      # |du_i|, i = 1..N-1
            dsig = ca.fabs(sig[:, 1:] - sig[:, :-1])                                # switch indicator at i
            pad = ca.DM.zeros(1, 2)
            dp = ca.horzcat(pad, du, pad)
            n1 = N - 1
            # control_jumps: max |du| over steps i-2..i+2 (du of step 0 is 0)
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
            costs.append(ca.vertcat(rms, bump, wrong))
        C = ca.horzcat(*costs)                                               # (3, B)
        tot = C[0, :] + weights.bump_weight * C[1, :] + weights.wrong_controller_weight * C[2, :]
        tot = ca.fmin(tot, float(weights.failure_cost))      # objective.cost's cap (a.e. differentiable)
        Jm = ca.sum2(tot) / Bn
        self.z, self.kmx, self.Jexpr = z, kv, Jm
        self.J = ca.Function("J", [z, kv], [Jm])
        self.parts = ca.Function("parts", [z, kv], [C, tot])
        self.JG = ca.Function("JG", [z, kv], [Jm, ca.gradient(Jm, z)])
        self.build_seconds = time.perf_counter() - t0

    # -- convenience --------------------------------------------------------
    @staticmethod
    def to_z(q):
        return np.log(np.asarray(q, float))

    @staticmethod
    def sharpness(k=100.0, w_e=None, k_w=None):
        """The relaxation vector ``(k, w_e, k_w)``: ``k`` of the simulator's
        smooth operations (per volt for the actuator; the LSE freeze), the
        supervisor's width ``w_e`` in metres (default ``DEFAULT_WE_K / k``) and
        the window-end sharpness ``k_w`` (default ``k / 25``)."""
        return [float(k), float(DEFAULT_WE_K / k if w_e is None else w_e),
                float(WINDOW_SHARPNESS_RATIO * k if k_w is None else k_w)]

    def value(self, q, k=100.0, **kw):
        """Mean relaxed cost at ``q = (e1, e2, t_p)``."""
        check_params(q, self.h)
        return float(self.J(self.to_z(q), self.sharpness(k, **kw)))

    def value_and_grad(self, q, k=100.0, **kw):
        """(J, dJ/dlog q) at ``q``."""
        check_params(q, self.h)
        J, g = self.JG(self.to_z(q), self.sharpness(k, **kw))
        return float(J), np.asarray(g, float).ravel()

    def breakdown(self, q, k=100.0, **kw):
        """Per-scenario (rms, bump, wrong_fraction) rows and costs."""
        C, tot = self.parts(self.to_z(q), self.sharpness(k, **kw))
        C = np.asarray(C)
        return [dict(rms_ratio=float(C[0, b]), bump=float(C[1, b]), wrong_fraction=float(C[2, b]),
                     cost=float(np.asarray(tot)[0, b])) for b in range(C.shape[1])]
