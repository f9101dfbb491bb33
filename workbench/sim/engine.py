"""The closed loop of Fig. 9 with the bumpless transfer of Fig. 13, stepped
at a fixed integration step ``h`` (issue items 1-8, 10).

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

The RST controller is re-solved from ``theta_hat`` every ``rst_period_s``
(10 ms by default) and at each plant jump (plant jumps are applied at the
next RST boundary); between re-solves its coefficients are constant. In a
batch each scenario decides on its own (its estimate moved by more than
``rst_rel_change``) and every batched matrix exponential scales each matrix
by its own norm, so a scenario's run does not depend on the scenarios
simulated beside it.

One definition, three evaluators: :func:`loop_step` is generic over ``ops``
(:mod:`workbench.sim.ops`): numpy (batched over scenarios, exact), casadi
exact (generated into a function evaluated by casadi's virtual machine:
the fast single-run path) and casadi smooth (tuning).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from workbench.errors import ScenarioError
from workbench.sim.bumpless import conditioning, latent_tracking, triplet_gains
from workbench.sim.hinf_ctrl import prepare_controller
from workbench.sim.linear import DiscreteLTI, discretize, lti_output, lti_update
from workbench.sim.mrac import lse_step, regressor, regressor_advance, regressor_filters, rst_blocks, rst_solve
from workbench.sim.ops import NUMPY
from workbench.sim.plant import BIG, actuator_step, plant_discrete, plant_step
from workbench.sim.reference import reference_block
from workbench.sim.scenario import Scenario, exogenous
from workbench.sim.supervisor import jump_detected, supervisor_step

__all__ = ["SimSettings", "Loop", "loop_step", "run_batch", "MAX_H_OMEGA", "OUT_NAMES", "EXO_NAMES"]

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

    def __init__(self, design, K, h, *, settings=SimSettings(), saturation=True, bumpless=True, mode="hybrid"):
        if mode not in ("hybrid", "hinf", "mrac"):
            raise ValueError(f"mode must be 'hybrid', 'hinf' or 'mrac', got {mode!r}")
        if K is None and mode != "mrac":
            raise ValueError(f"mode {mode!r} needs the H-infinity controller: pass controller=K "
                             "(a control.StateSpace with inputs (y1 = x-z, y2 = z'')); the design has none")
        self.design, self.h, self.settings = design, h, settings
        pl = design.plant
        self.check_step(design, h)
        self.mode, self.bumpless = mode, bool(bumpless)
        self.u_sat = pl.saturation_v if saturation else BIG
        self.du_max = pl.valve_rate_limit_v_per_s * h if (saturation and math.isfinite(pl.valve_rate_limit_v_per_s)) else BIG
        self.ref = reference_block(design, h, settings.reference_form)
        from workbench.lti.realize import realize
        self.Gf = discretize(realize(design.G_f), h)
        self.Fy, self.Fu = regressor_filters(design, h, settings.lse_lambda_1)
        if K is None:
            from workbench.sim.hinf_ctrl import builtin_controller
            K = builtin_controller(design)   # only as a latent placeholder in mode "mrac"
        self.K, self.m_K = prepare_controller(K, h)
        self.F_L, self.T_L, self.Q_L = triplet_gains(design.bumpless)
        self.lam = design.bumpless.lam
        sup = design.supervisor
        self.a_f = math.exp(-2 * math.pi * sup.error_filter_hz * h)
        self.theta_s = tuple(float(x) for x in pl.theta)
        self.sup = dict(a_f=self.a_f, e1=sup.e1, e2=sup.e2, lock={"hybrid": -1, "hinf": 0, "mrac": 1}[mode],
                        e_scale=settings.e_scale_m)
        self.n_rst = max(1, int(round(settings.rst_period_s / h)))
        mr = design.mrac
        self.kappa = float(mr.normalization_s)
        self.cov_reset = bool(mr.covariance_reset)
        self.p0 = float(mr.p0)
        self.p_max = settings.p_cap_factor * self.p0
        self.P0_flat = (self.p0 * np.eye(3)).reshape(9, 1)
        self.sizes = {"xp": 3, "up": 1, "xr": self.ref.n, "xf": self.Gf.n, "xK": self.K.n, "uKh": 1,
                      "xly": 3, "xlu": 3, "th": 3, "P": 9, "xC1": 3, "xC2": 3, "e_f": 1, "run": 1,
                      "e_max": 1, "sigma": 1, "rK": 1, "rM": 1, "rKp": 1, "rMp": 1, "y1h": 1, "y2h": 1}

    @staticmethod
    def check_step(design, h):
        if not (h > 0 and math.isfinite(h)):
            raise ScenarioError(f"step_s must be positive, got {h}")
        pl = design.plant
        w = [math.sqrt(pl.a2), pl.a1, max(abs(complex(p)) for p in design.mrac.G_m.poles),
             max(abs(complex(p)) for p in design.G_f.poles)]
        wmax = max(w)
        if h * wmax > MAX_H_OMEGA:
            raise ScenarioError(f"step_s = {h:g} s is too coarse for the dynamics: the fastest kept pole is "
                                f"{wmax:.4g} rad/s and h*w = {h * wmax:.3g} > {MAX_H_OMEGA} "
                                f"(use step_s <= {MAX_H_OMEGA / wmax:.3g} s)")

    # -- initial state ----------------------------------------------------
    def initial_state(self, theta0):
        th0 = np.atleast_2d(theta0)
        B = th0.shape[0]
        s = {k: np.zeros((n, B)) for k, n in self.sizes.items()}
        s["th"] = (th0 / np.array(self.theta_s)).T.copy()
        s["P"] = np.tile(self.P0_flat, (1, B))
        s["e_max"][:] = 1.0e3                       # no window finished yet: "not identified"
        s["sigma"][:] = 1.0 if self.mode == "mrac" else 0.0
        return s

    def params(self, theta_plant, Rst_blocks, guard_ok, plant_d=None):
        """Per-chunk parameters; ``plant_d`` = ``plant_discrete(theta_plant, h)``
        if the caller already has it (it changes only at plant jumps)."""
        Ad, Bd = plant_discrete(theta_plant, self.h) if plant_d is None else plant_d
        (P1, G1, C1, D1), (P2, G2, C2, D2) = Rst_blocks
        g1 = np.einsum("bij,bjk->b", C1, G1)[None, :]
        return {"g1": g1, "Ad": Ad, "Bd": Bd, "P1": P1, "G1": G1, "C1": C1, "P2": P2, "G2": G2, "C2": C2, "D2": D2,
                "guard": np.asarray(guard_ok, float)[None, :]}


def _row(x, i):
    return x[i:i + 1]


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
    # -- sensors (issue item 1) with the fault reaction (hold last sample) --
    y1 = ops.where(x["ok1"], _row(s["xp"], 0) + x["bear"] + x["n1"], s["y1h"])
    y2 = ops.where(x["ok2"], x["zdd"] + x["n2"], s["y2h"])
    fault = 1.0 - x["ok1"] * x["ok2"]
    bad = fault + (1.0 - P["guard"]) - fault * (1.0 - P["guard"])      # logical OR of indicators
    sigma = s["sigma"]
    bl = 1.0 if L.bumpless else 0.0
    decay = conditioning(1.0, L.lam, h)
    trip = {"F_L": L.F_L, "T_L": L.T_L, "Q_L": L.Q_L}
    # -- skyhook reference (Eq. 2 / 18) and G_f (Eq. 8) ---------------------
    x_ref = lti_output(s["xr"], y2, L.ref, ops)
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
    yK0 = ops.vcat([y1, y2])
    Kfree = ops.mv(K.C @ K.A, s["xK"]) + ops.mv(K.C @ K.B + K.D, yK0)
    gK = float((K.C @ K.B[:, :1] + K.D[:, :1])[0, 0])
    # the latent output answers r one step later: track the one-step (linear)
    # extrapolation of the applied control
    rK_track = latent_tracking(2.0 * u_pM - s["up"], Kfree, gK, trip, ops)   # MRAC -> H-inf direction
    # reference conditioning (Fig. 13) continued with a double pole at e^{-lambda h}:
    # r[k] = 2a r[k-1] - a^2 r[k-2] matches r1(t0) AND its rate at the switch, then
    # decays like (1 + c (t - t0)) e^{-lambda (t - t0)}; holding r1(t0) with its rate cut
    # to zero (the plain r1(t0) e^{-lambda(t-t0)}) kicks C_L1, whose gain is ~3e7/s.
    condK = 2.0 * decay * s["rK"] - decay * decay * s["rKp"]
    condM = 2.0 * decay * s["rM"] - decay * decay * s["rMp"]
    rK = ops.where(sigma, bl * rK_track, bl * condK)
    yK = ops.vcat([y1 + rK, y2])
    tick = x["tick"]
    u_K = ops.where(tick, ops.mv(K.C, s["xK"]) + ops.mv(K.D, yK), s["uKh"])
    # -- switch (sigma: 0 H-inf active, 1 MRAC active) -----------------------
    u_A = ops.where(sigma, u_M, u_K)
    u_L = ops.where(sigma, u_K, u_M)
    u_p = actuator_step(u_A, s["up"], act, ops)
    # -- latent loop of Sec. 7.2 on C_L1: u_L1 -> u_A - u_L2 (Eq. 25) -------
    M1free = ops.mv(P["C1"], ops.mv(P["P1"], s["xC1"]) + ops.mv(P["G1"], x_ref))
    g1 = P["g1"]
    # C_L2's feedthrough -s3 multiplies y_f[k+1], known now (G_f strictly proper: y_f[k+1] =
    # C_f xf[k+1]); with y_f[k] instead, the error -s3 (y_f[k+1] - y_f[k]) is ~1 V per step
    # after a plant jump (s3 ~ 3e4 V/m for the jumped plant against ~200 nominal)
    xf_next = lti_update(s["xf"], y1, L.Gf, ops)
    y_f_next = lti_output(xf_next, 2.0 * y1 - s["y1h"], L.Gf, ops)
    u_L2_next = ops.mv(P["C2"], ops.mv(P["P2"], s["xC2"]) + ops.mv(P["G2"], y_f)) + ops.mv(P["D2"], y_f_next)
    rM_track = latent_tracking(2.0 * u_p - s["up"] - u_L2_next, M1free, g1, trip, ops)   # Eq. 25 at k+1
    rM = ops.where(sigma, bl * condM, bl * rM_track)
    r_in = x_ref + rM
    # LSE frozen while the amplifier saturates: saturated, violently oscillating
    # data (an unstable MRAC after a plant jump) bias the sampled-data regression
    sat_now = ops.lt(L.u_sat, ops.abs(u_A))
    freeze = fault + sat_now - fault * sat_now
    # -- LSE (Eqs. 4-6) -------------------------------------------------------
    xly, xlu = regressor_advance(s["xly"], s["xlu"], s["y1h"], y1, s["up"], L.Fy, L.Fu, ops)
    z, phi = regressor(xly, xlu, y1, L.Fy, L.Fu, ops)
    th, Pc, e = lse_step(s["th"], s["P"], z, phi,
                         {"theta_s": L.theta_s, "y_s": L.settings.lse_scale_m, "h": h,
                          "alpha": L.design.mrac.forgetting_factor,
                          "p_max": L.p_max, "freeze": freeze,
                          "kappa": L.kappa}, ops)
    # -- supervisor (Eq. 19, Fig. 10) -----------------------------------------
    sup = supervisor_step({k: s[k] for k in ("e_f", "run", "e_max", "sigma")}, e, x["win_end"], bad, L.sup, ops)
    # covariance resetting (plant-jump detection, design key mrac.covariance_reset): on the
    # step at which the window's running max of |e_f| first exceeds e2 (so that this window's
    # Eq. 19 value will exceed e2) right after a converged window (last e_max < e1), and not in
    # a window poisoned by a fault, restart Eq. 6 from P(0) = p0 I: the data recorded before a
    # plant jump are discarded at once. Without it forgetting (memory 1/alpha = 5 s) mixes pre-
    # and post-jump data, whose least-squares compromise is theta_hat -> c theta with c << 1
    # (phi^T theta ~ 0 fits both data sets to within z = p^3/Lambda y, ~3 % of the regressor).
    # It is not deferred to the window end: 0.5 s of mixed data already collapse theta_hat.
    if L.cov_reset:
        reset = jump_detected(s, sup, x["win_end"], L.sup, ops)
        Pc = ops.where(reset, 0.0 * Pc + L.P0_flat, Pc)
    # -- state update ----------------------------------------------------------
    xp = s["xp"]
    sn = {
        "xp": plant_step(xp, u_p, P["Ad"], P["Bd"], ops), "up": u_p,
        "xr": lti_update(s["xr"], y2, L.ref, ops), "xf": xf_next,
        "xK": ops.where(tick, lti_update(s["xK"], yK, K, ops), s["xK"]) if K.n else s["xK"],
        "uKh": u_K,
        "xly": xly, "xlu": xlu,
        "th": th, "P": Pc,
        "xC1": ops.mv(P["P1"], s["xC1"]) + ops.mv(P["G1"], r_in),
        "xC2": ops.mv(P["P2"], s["xC2"]) + ops.mv(P["G2"], y_f),
        "rK": rK, "rM": rM, "rKp": s["rK"], "rMp": s["rM"], "y1h": y1, "y2h": y2, **sup,
    }
    ths = L.theta_s
    out = {"u": u_p, "u_A": u_A, "u_L": u_L, "u_K": u_K, "u_M": u_M, "u_L1": u_L1, "u_L2": u_L2,
           "sigma": sigma, "e": e, "e_max": s["e_max"], "a1_hat": _row(s["th"], 0) * ths[0],
           "a2_hat": _row(s["th"], 1) * ths[1], "b_hat": _row(s["th"], 2) * ths[2],
           "x_r": _row(xp, 0), "x_ref": x_ref, "zdd": x["zdd"],
           "xdd": x["zdd"] + _row(xp, 2) + x["bear_acc"], "r_in": r_in, "fault": bad}
    return sn, out


# ---------------------------------------------------------------------------
# the stepping loop (numpy, batched over scenarios; optional casadi chunks)
# ---------------------------------------------------------------------------
def chunk_bounds(N, n_rst):
    """RST chunk boundaries (steps). The first chunk is half as long so that
    the re-solve instants never coincide with the supervisor's window ends
    (multiples of t_p): a re-solve changes the RST realization and would add
    its own output step to a switch."""
    b = np.r_[0, np.arange(max(1, n_rst // 2), N, n_rst), N]
    return np.unique(b)


def _jump_schedule(sc: Scenario, design, bounds, h):
    """Plant theta per RST chunk index: list of (chunk_index, theta); a jump is
    applied at the first chunk boundary at or after its time."""
    out = []
    for j in sc.jumps:
        k = int(math.ceil(j.time_s / h - 1e-9))
        c = int(np.searchsorted(bounds, k, side="left"))
        out.append((c, (j.a1, j.a2, j.b)))
    return out


def _scatter_rows(old, rows, new):
    """A copy of batched array ``old`` with ``old[rows] = new``."""
    out = np.array(old, copy=True)
    out[rows] = new
    return out


def run_batch(design, scenarios, K, *, mode="hybrid", bumpless=True, settings=SimSettings(), backend="numpy",
              record=True, jit=False):
    """Simulate several scenarios side by side (same step and duration).

    Returns
    -------
    dict with ``t`` (N,), ``out`` {name: (B, N)}, ``status`` list, ``events``
    list of lists, ``wall_seconds``, ``loop`` (the :class:`Loop`),
    ``final_state`` and ``schedule``: the per-RST-chunk parameters, for
    models that replay the run (:mod:`workbench.tune.relaxed`): ``bounds``
    (chunk boundaries, steps), and per simulated chunk ``params`` (the
    :meth:`Loop.params` dict the chunk ran with), ``theta_rst`` (B, 3: the
    estimate each scenario's RST controller was solved at, :func:`rst_solve`;
    rows whose guard tripped keep the last good one), ``theta_plant`` (B, 3:
    the true plant, after jumps) and ``guard`` (B,: the Diophantine guard).
    """
    t0 = time.perf_counter()
    scs = list(scenarios)
    h = scs[0].step_s
    N = scs[0].n_steps
    if any(abs(s.step_s - h) > 0 or s.n_steps != N for s in scs):
        raise ScenarioError("a batch needs scenarios of equal step_s and duration_s")
    sat = scs[0].saturation
    L = Loop(design, K, h, settings=settings, saturation=sat, bumpless=bumpless, mode=mode)
    Bn = len(scs)
    ex = [exogenous(s, design.supervisor.t_p) for s in scs]
    X = {k: np.stack([e[k] for e in ex]) for k in EXO_NAMES if k != "tick"}      # (B, N)
    tick = np.zeros(N)
    tick[::L.m_K] = 1.0
    X["tick"] = np.tile(tick, (Bn, 1))
    theta_nom = np.array(design.plant.theta)
    theta_plant = np.tile(theta_nom, (Bn, 1))
    theta0 = np.array([s.theta0 if s.theta0 is not None else theta_nom for s in scs], float)
    s = L.initial_state(theta0)
    bounds = chunk_bounds(N, L.n_rst)
    sched = [_jump_schedule(sc, design, bounds, h) for sc in scs]
    R, S, T, ok = rst_solve(theta0, design)
    R0, S0, T0, _ = rst_solve(theta_nom, design)
    for arr, a0 in ((R, R0), (S, S0), (T, T0)):
        arr[~ok] = a0[0]
    # the estimate each scenario's RST in use was solved at (guarded rows keep their last one)
    theta_rst = np.where(ok[:, None], theta0, theta_nom[None, :])
    blocks = rst_blocks(R, S, T, h)
    cur = [R, S, T]
    sched_out = {"bounds": bounds, "theta_rst": [], "theta_plant": [], "guard": [], "params": []}
    outs = {k: np.zeros((Bn, N)) for k in OUT_NAMES} if record else None
    status = ["ok"] * Bn
    events = [[] for _ in range(Bn)]
    n_chunks = len(bounds) - 1
    alive = np.ones(Bn, bool)
    runner = None
    if backend == "casadi":
        from workbench.sim.compiled import CasadiRunner
        runner = CasadiRunner(L, jit=(Bn > 1 and jit))
    guard_prev = ok.copy()
    Xarr = np.stack([X[k] for k in EXO_NAMES])      # (9, B, N)
    for c in range(n_chunks):
        k0, k1 = int(bounds[c]), int(bounds[c + 1])
        # plant jumps at this RST boundary
        for b in range(Bn):
            for (cj, th) in sched[b]:
                if cj == c:
                    theta_plant[b] = th
                    events[b].append({"t": k0 * h, "event": "plant jump", "theta": list(th)})
        jumped = any(cj == c for sch in sched for (cj, _) in sch)
        th_hat = (s["th"].T * np.array(L.theta_s))
        # each scenario re-solves ITS RST when its own estimate has moved: a batch-wide trigger
        # made a scenario's run depend on the other scenarios simulated beside it
        rows = np.flatnonzero(np.max(np.abs(th_hat - th_solved) / np.abs(np.array(L.theta_s)), axis=1)
                              > settings.rst_rel_change) if c > 0 else np.zeros(0, int)
        changed = rows.size > 0
        if c == 0:
            th_solved = theta0.copy()
        if changed:
            th_solved[rows] = th_hat[rows]
            Rn, Sn, Tn, okn = rst_solve(th_hat[rows], design)
            R, S, T = (a.copy() for a in cur)
            good = rows[okn]
            for arr, new in zip((R, S, T), (Rn, Sn, Tn)):
                arr[good] = new[okn]            # guard: rows whose solve failed keep their controller
            ok = ok.copy()
            ok[rows] = okn
            theta_rst = theta_rst.copy()
            theta_rst[good] = th_hat[good]
            cur = [R, S, T]
            # only the re-solved rows' blocks change: each row's ZOH depends on its own
            # coefficients alone (per-matrix expm scaling), so scattering them is exact
            fresh = rst_blocks(R[rows], S[rows], T[rows], h)
            blocks = tuple(tuple(_scatter_rows(old, rows, new) for old, new in zip(ob, nb))
                           for ob, nb in zip(blocks, fresh))
            for b in np.flatnonzero(ok != guard_prev):
                events[b].append({"t": k0 * h, "event": "RST guard " + ("cleared" if ok[b] else
                                  "tripped (b_hat below b_min or ill-posed Diophantine): forced H-inf")})
            guard_prev = ok.copy()
        if c == 0 or jumped:
            plant_d = plant_discrete(theta_plant, h)     # exact ZOH of every scenario's plant
        if c == 0 or changed or jumped:
            P = L.params(theta_plant, blocks, ok, plant_d=plant_d)
            rec = (theta_rst.copy(), theta_plant.copy(), ok.copy())
        for key, v in zip(("theta_rst", "theta_plant", "guard"), rec):
            sched_out[key].append(v)
        sched_out["params"].append(P)
        if runner is not None:
            s, o = runner.run_chunk(s, Xarr[:, :, k0:k1], P)
            if record:
                for k in OUT_NAMES:
                    outs[k][:, k0:k1] = o[k]
        else:
            for k in range(k0, k1):
                xk = {n: X[n][:, k][None, :] for n in X}
                s, o = loop_step(L, s, xk, P, NUMPY)
                if record:
                    for n in OUT_NAMES:
                        outs[n][:, k] = o[n][0]
        # divergence / garbage check at each chunk end
        bad = ~(np.all(np.isfinite(s["xp"]), axis=0) & np.all(np.isfinite(s["th"]), axis=0)
                & np.all(np.isfinite(s["xK"]), axis=0) & np.all(np.isfinite(s["xC1"]), axis=0)) | \
            (np.abs(s["xp"][0]) > settings.diverge_limit_m)
        newbad = bad & alive
        for b in np.flatnonzero(newbad):
            status[b] = (f"diverged at t = {k1 * h:.4g} s (|x_r| = {abs(s['xp'][0, b]):.3g} m > "
                         f"{settings.diverge_limit_m} m or non-finite state)")
            alive[b] = False
            if record:
                for n in OUT_NAMES:
                    outs[n][b, k1:] = np.nan
        if not alive.any():
            break
        if bad.any():
            for k in s:
                s[k][:, bad] = 0.0          # frozen (already reported); keeps the batch finite
    for b in range(Bn):
        okb = (X["ok1"][b] > 0.5) & (X["ok2"][b] > 0.5)
        starts = np.flatnonzero(~okb & np.r_[True, okb[:-1]])
        for k in starts:
            which = "LVDT" if X["ok1"][b, k] < 0.5 else "accelerometer"
            events[b].append({"t": k * h, "event": f"{which} sample missing or NaN: held the last valid sample, "
                              "froze the LSE, supervisor fell back to H-inf (window poisoned)"})
        events[b].sort(key=lambda ev: ev["t"])
    return {"t": np.arange(N) * h, "out": outs, "status": status, "events": events,
            "wall_seconds": time.perf_counter() - t0, "loop": L, "final_state": s, "schedule": sched_out}
