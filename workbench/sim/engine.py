"""The stepping loop: :func:`run_batch` simulates several scenarios side by
side through the loop of :mod:`workbench.sim.step`.

Three parts, each in its own module: the timeline (:class:`~workbench.sim.schedule.Schedule`:
RST chunk boundaries every ``rst_period_s``, plant jumps applied at the next boundary, the rule
that decides at a boundary which scenarios re-solve their RST controller and which hold it),
the runner that steps the chunks between boundaries (:mod:`workbench.sim.runners`: numpy, the
reference; casadi's virtual machine; the compiled library, which runs on through the
boundaries at which nothing happens and re-solves there itself) and the result
(:class:`~workbench.sim.batch_result.BatchResult`). This module does what happens at a
boundary: jumps, re-solves (each scenario on its own, so that its run does not depend on the
scenarios simulated beside it; every batched matrix exponential scales each matrix by its
own norm for the same reason), the per-chunk parameters, divergence and the event log.

Options beyond the paper (design keys, all off in designs/zhang2005.toml): most are
inside :func:`~workbench.sim.step.loop_step`, so every runner gets them; two are
evaluated at the RST re-solves and passed to the step as per-chunk
parameters: ``[mrac] rst_max_step`` (``hold``: under MRAC a re-solve whose
estimate moved faster than that is not applied and the supervisor falls back)
and ``[supervisor] robust_check`` (``rob``, :func:`~workbench.sim.mrac.rst_robust`).

``[supervisor] engage_check`` is refreshed at the first boundary where a row's test is
:data:`~workbench.sim.engage.EVERY_S` old, whatever runner steps the chunks (a run ends there),
so that the refresh instants never depend on where a runner stops nor on the scenarios beside
it; a row's refresh that no step can read before its next one (it cannot engage meanwhile) is
deferred and evaluated only if a later stop finds it could be read (:mod:`workbench.sim.deferral`;
the run is the same bit for bit). Without ``robust_check`` the guard's robust check of a re-solved row (``hinf_guard``) is
evaluated only once that row's guard could read it (:func:`_fresh_rob`), and the compiled library
re-solves itself through the boundaries in between (it stops at the re-solve of a row whose guard
could engage before the run ends).
"""

from __future__ import annotations

import importlib.util
import time

import numpy as np

from workbench.errors import DIVERGED, OK, ScenarioError
from workbench.sim.batch_result import BatchResult, RunSchedule
from workbench.sim.codegen import find_compiler
from workbench.sim.compiled import compiled_runner, unavailable
from workbench.sim.deferral import Deferral
from workbench.sim.engage import EVERY_S, UNSTABLE_M2
from workbench.sim.mrac import rst_blocks, rst_robust, rst_solve
from workbench.sim.plant import plant_discrete
from workbench.sim.runners import LibraryRunner, NumpyRunner, RstState, VmRunner
from workbench.sim.scenario import exogenous
from workbench.sim.schedule import Schedule, chunk_bounds
from workbench.sim.step import EXO_NAMES, MAX_H_OMEGA, OUT_NAMES, Loop, SimSettings, loop_step

__all__ = ["SimSettings", "Loop", "loop_step", "run_batch", "chunk_bounds", "MAX_H_OMEGA", "OUT_NAMES",
           "EXO_NAMES", "BACKENDS", "resolve_backend", "BatchResult", "RunSchedule", "make_runner"]

BACKENDS = ("numpy", "casadi", "compiled")


def _scatter_rows(old, rows, new):
    """A copy of batched array ``old`` with ``old[rows] = new``."""
    out = np.array(old, copy=True)
    out[rows] = new
    return out


def resolve_backend(backend="auto"):
    """The runner ``backend`` names: ``"auto"`` is ``"compiled"`` when casadi imports and a C
    compiler is on the PATH, else ``"casadi"`` (virtual machine) when casadi imports, else
    ``"numpy"``; the others are returned as they are (all compute the same run)."""
    if backend != "auto":
        if backend not in BACKENDS:
            raise ValueError(f"backend must be one of {', '.join(BACKENDS)} or 'auto', got {backend!r}")
        return backend
    if importlib.util.find_spec("casadi") is None:
        unavailable("casadi is not installed: the simulator runs the numpy reference step (~1x real time; "
                    "install casadi and a C compiler for the compiled one)")
        return "numpy"
    if find_compiler() is None:
        unavailable("compiled simulator unavailable (no C compiler found: $CC, cc, gcc, clang); "
                    "using casadi's virtual machine")
        return "casadi"
    return "compiled"


def make_runner(backend, L, ex, rec_names, sched, *, log=False, jit=False):
    """The :class:`~workbench.sim.runners.Runner` of ``backend`` (:func:`resolve_backend`'s
    names; ``"compiled"`` falls back to ``"casadi"`` with a warning where the library cannot be
    built) for loop ``L``, exogenous signals ``ex`` (one dict per scenario), the recorded outputs
    ``rec_names`` and schedule ``sched``; ``log``: the compiled runner keeps each chunk's
    parameters (for :class:`~workbench.sim.batch_result.RunSchedule`)."""
    backend = resolve_backend(backend)
    if backend == "compiled":
        compiled = compiled_runner(L)
        if compiled is not None:
            return LibraryRunner(compiled, ex, rec_names, sched, log=log)
        backend = "casadi"
    if backend == "casadi":
        return VmRunner(L, ex, rec_names, sched, jit=jit)
    return NumpyRunner(L, ex, rec_names, sched)


def _guard_events(events, old, new, t):
    """The guard verdicts that changed at time ``t``, as events."""
    for b in np.flatnonzero(new != old):
        events[b].append({"t": t, "event": "RST guard " + ("cleared" if new[b] else
                          "tripped (b_hat below b_min or ill-posed Diophantine): forced H-inf")})


def _initial_rst(L, design, theta0, coef_nom, h):
    """The RST controllers at t = 0 (a row whose solve fails runs the nominal's, guard off)."""
    R, S, T, ok = rst_solve(theta0, design, h)
    R0, S0, T0, _ = rst_solve(coef_nom, design, h)
    for arr, a0 in ((R, R0), (S, S0), (T, T0)):
        arr[~ok] = a0[0]
    theta_rst = np.ascontiguousarray(np.where(ok[:, None], theta0, coef_nom[None, :]), dtype=float)
    rob = rst_robust(R, S, theta_rst, design, L.coef_box) if L.rob_needed else np.ones(len(ok), bool)
    return RstState([R, S, T], rst_blocks(R, S, T, h), ok, theta_rst,
                    np.ascontiguousarray(theta0, dtype=float).copy(), rob)


def _apply_resolve(runner, rst, rows, th_hat, L, h, stale=None):
    """Re-solve the RST controllers of ``rows`` at ``th_hat[rows]`` (:class:`RstState` updated;
    a row whose guard trips keeps its controller). Returns the guard verdicts before. ``stale``
    (B,) bool: the robust check of the re-solved rows is left to :func:`_fresh_rob` (marked here)."""
    rst.th_solved[rows] = th_hat[rows]
    Rn, Sn, Tn, okn = runner.resolve(rows, th_hat[rows], rst)
    good = rows[okn]
    R, S, T = (a.copy() for a in rst.cur)
    for arr, new in zip((R, S, T), (Rn, Sn, Tn)):
        arr[good] = new[okn]
    old = rst.ok
    rst.ok = old.copy()
    rst.ok[rows] = okn
    rst.theta_rst = rst.theta_rst.copy()
    rst.theta_rst[good] = th_hat[good]
    rst.cur = [R, S, T]
    if L.rob_needed:
        rst.rob = rst.rob.copy()
        rst.rob[rows] = False
        if stale is not None:
            stale[good] = True
        else:
            rst.rob[good] = rst_robust(Rn[okn], Sn[okn], th_hat[good], L.design, L.coef_box)
    if runner.needs_blocks:
        # only the re-solved rows' blocks change: each row's ZOH depends on its own coefficients
        # alone (per-matrix expm scaling), so scattering them is exact
        fresh = rst_blocks(R[rows], S[rows], T[rows], h)
        rst.blocks = tuple(tuple(_scatter_rows(o, rows, n) for o, n in zip(ob, nb)) for ob, nb in zip(rst.blocks, fresh))
    return old


def _chunks_to_refresh(c, bounds, last, sigma, every_row, h):
    """The chunks from boundary ``c`` to the next boundary where
    :meth:`~workbench.sim.engage.EngagePredictor.refresh` tests a row (``last`` (B,): each row's
    last refresh, steps): the first whose distance from a row's ``last`` is :data:`EVERY_S` or more.
    ``every_row`` (abort_predicted): every due row is refreshed; else only those under H-infinity,
    and a due row under MRAC is tested at the first boundary after its fall back, which only a
    one-chunk run finds (1 then)."""
    thr = EVERY_S / h
    k0 = int(bounds[c])
    if not every_row and np.any((k0 - last >= thr) & (sigma >= 0.5)):
        return 1
    due = np.flatnonzero(bounds[c + 1:] - np.min(last) >= thr)
    return int(due[0]) + 1 if due.size else len(bounds) - 1 - c


def _fresh_rob(rst, stale, s, L, steps):
    """The robust check (:func:`~workbench.sim.mrac.rst_robust`) of the re-solved rows whose
    guard could engage MRAC within the next ``steps`` steps; returns whether any verdict was
    computed (the per-chunk parameters then change).

    Notes
    -----
    Without ``robust_check`` the verdict ``rob`` is read by the guard's engagement alone
    (:func:`~workbench.sim.supervisor.guard_step`), which needs H-infinity degraded for
    ``g_h > guard_settle_s / 5`` at least; ``g_h`` grows by ``h`` a step at most, so a row with
    ``g_h + (steps + 1) h <= guard_settle_s / 5`` cannot read it before the next boundary the
    engine stops at: its check waits (the same function of the same R, S and estimate, whenever
    it is evaluated). The extra step covers the rounding of the sum.
    """
    if not stale.any():
        return False
    # (the compiled library's stop at a re-solve applies the same bound: codegen.DRIVER)
    near = stale & (s["g_h"][0] + (steps + 1) * L.h > 0.2 * L.guard_p["g_settle"])
    if not near.any():
        return False
    R, S, _ = rst.cur
    rst.rob = rst.rob.copy()
    rst.rob[near] = rst_robust(R[near], S[near], rst.theta_rst[near], L.design, L.coef_box)
    stale[near] = False
    return True


def run_batch(design, scenarios, K, *, mode="hybrid", bumpless=True, settings=SimSettings(), backend="numpy",
              record=True, jit=False, schedule=None, signals=None, defer_engage=True) -> BatchResult:
    """Simulate several scenarios side by side (same step and duration).

    ``backend``: ``"numpy"`` (the reference), ``"casadi"`` (the same step generated and
    evaluated by casadi's virtual machine; ``jit=True`` compiles the mapped step of a batch),
    ``"compiled"`` (generated C, built once per loop structure and cached on disk, run over
    whole chunks of the horizon; falls back to ``"casadi"`` with a warning where no C compiler
    works) or ``"auto"`` (:func:`resolve_backend`).

    ``record``: True (every output of :data:`OUT_NAMES`), False (none: ``outputs`` is None) or a
    sequence of output names (only those are kept, e.g. what a run's metrics need).
    ``schedule``: keep the per-chunk parameters (:class:`~workbench.sim.batch_result.RunSchedule`,
    for models that replay the run, :mod:`workbench.tune.relaxed`); default: whether anything is
    recorded. ``signals``: the scenarios' exogenous signals
    (:func:`~workbench.sim.scenario.exogenous` of each, at the design's ``t_p``) when the caller
    has them already, e.g. from the same draws run in another mode; read, never written.
    ``defer_engage``: engage_check's refreshes that no step can read before the row's next
    refresh are evaluated only if a later stop finds they could be (:mod:`workbench.sim.deferral`;
    the same run bit for bit); False evaluates every due row at each refresh (the reference the
    deferral is tested against). Off where the per-chunk parameters are kept (``schedule``).

    Returns
    -------
    BatchResult
        Per scenario: status (:data:`~workbench.errors.OK` or :data:`~workbench.errors.DIVERGED`
        with the reason beside it), events, switch and saturation times, the recorded series.
    """
    t0 = time.perf_counter()
    scs = list(scenarios)
    h = scs[0].step_s
    N = scs[0].n_steps
    if any(abs(s.step_s - h) > 0 or s.n_steps != N for s in scs):
        raise ScenarioError("a batch needs scenarios of equal step_s and duration_s")
    L = Loop(design, K, h, settings=settings, saturation=scs[0].saturation, bumpless=bumpless, mode=mode,
             truth=[s.truth for s in scs])     # truth plants beyond the model (None: the model)
    Bn = len(scs)
    if signals is not None and len(signals) != len(scs):
        raise ValueError(f"signals: {len(signals)} for {len(scs)} scenarios")
    ex = [exogenous(s, design.supervisor.t_p) for s in scs] if signals is None else [dict(e) for e in signals]
    tick = np.zeros(N)
    tick[::L.m_K] = 1.0
    for e in ex:
        e["tick"] = tick
    theta_nom = np.array(design.plant.theta)
    theta_plant = np.tile(theta_nom, (Bn, 1))
    theta0 = np.array([s.theta0 if s.theta0 is not None else theta_nom for s in scs], float)
    # the estimator's coefficients (workbench.sim.plant.PlantClass; the paper's: (a1, a2, b) itself)
    theta0 = L.pclass.coefficients(theta0)
    coef_nom = L.pclass.coefficients(theta_nom)
    if L.box is not None:       # P(0) = p0 I: the P-weighted projection of theta0 is plain clipping
        mb = np.array(L.coef_box, float)
        theta0 = np.clip(theta0, mb[:, 0], mb[:, 1])
    s = L.initial_state(theta0)
    sched = Schedule.of(scs, L, N)
    rst = _initial_rst(L, design, theta0, coef_nom, h)
    rec_names = OUT_NAMES if record is True else tuple(record or ())
    if any(k not in OUT_NAMES for k in rec_names):
        raise ValueError(f"record: unknown outputs {[k for k in rec_names if k not in OUT_NAMES]}")
    keep_schedule = bool(rec_names) if schedule is None else bool(schedule)
    runner = make_runner(backend, L, ex, rec_names, sched, log=keep_schedule, jit=jit)
    outs = runner.outputs
    status, reasons = [OK] * Bn, [""] * Bn
    events = [[] for _ in range(Bn)]
    alive = np.ones(Bn, bool)
    theta_s = np.array(L.theta_s)
    recorded = RunSchedule(sched.bounds)
    hold = np.zeros(Bn, bool)
    # [supervisor] engage_check (sim/engage.py): each row's test, refreshed from its accelerometer record
    pay, m2, pay_last = np.zeros(Bn), np.full(Bn, UNSTABLE_M2), np.full(Bn, -10 ** 9)
    # [supervisor] abort_predicted: H-inf's predicted ratio on every row, under MRAC too
    qh = np.full(Bn, UNSTABLE_M2) if (L.engage is not None and L.guard_p.get("live", False)) else None
    worst = np.full(Bn, np.inf)         # the test's ratio behind pay (recorded for the relaxed model)
    # the accelerometer records (B, N): the exogenous z'' + n2 (engage_check's spectra are of the
    # measurement before the step's quantization and fault hold)
    y2rec = np.array([e["zdd"] + e["n2"] for e in ex]) if L.engage is not None else None
    n_chunks = sched.n_chunks
    # the guard's robust check of a re-solved row evaluated when its guard could read it
    # (_fresh_rob): where nothing replays the per-chunk parameters (no schedule kept) and
    # robust_check (which reads it at every step) is off
    stale = np.zeros(Bn, bool) if (L.rob_needed and not L.robust_check and not keep_schedule) else None
    # the compiled library re-solves (and holds) itself through a run whose re-solves nothing in
    # the engine needs at once: engage_check reads the RST at its refreshes only, the guard's
    # robust check is read (and evaluated, _fresh_rob) only where the guard could engage
    own_ok = (isinstance(runner, LibraryRunner) and runner.lib.may_resolve
              and (not L.rob_needed or stale is not None))
    # ... and asks for the robust check of a re-solved row (_fresh_rob's function of the same estimate
    # and RST) at the boundary before the first chunk whose steps its guard could read it in, and runs
    # on: _fresh_rob then covers the first chunk of each run only
    rob_out = np.full(Bn, np.nan) if own_ok and L.rob_needed else None

    # engage_check's refreshes deferred where no step can read them before the row's next one
    # (the compiled library's runs: the run a deferral missed is run again from a snapshot)
    deferral = Deferral(L, ex[0]["win_end"], sched.bounds) if (
        L.engage is not None and defer_engage and not keep_schedule and isinstance(runner, LibraryRunner)) else None
    stale_f = None

    def chunks_allowed(n_due):
        """The chunks the coming run may step: one while a row holds its RST and the runner cannot
        re-solve itself, else up to the next due refresh."""
        return 1 if hold.any() and not (own_ok or runner.resolves_itself) else n_due

    def run_end(n_due):
        """The last boundary the coming run can reach (the runner may stop before it)."""
        return int(sched.bounds[min(c + chunks_allowed(n_due), n_chunks)])

    def rob_check(th, R, S, T):
        return bool(rst_robust(R[None, :], S[None, :], th[None, :], L.design, L.coef_box)[0])

    c = 0
    while c < n_chunks:
        k0 = int(sched.bounds[c])
        jumps = sched.jumps_at(c)
        for b, th in jumps:
            theta_plant[b] = th
            events[b].append({"t": k0 * h, "event": "plant jump", "theta": list(th)})
        th_hat = s["th"].T * theta_s
        decision = sched.decide(c, th_hat, rst.th_solved, s["sigma"][0])
        hold_prev, hold = hold, decision.hold
        rows = decision.resolve
        if rows.size:
            _guard_events(events, _apply_resolve(runner, rst, rows, th_hat, L, h, stale), rst.ok, k0 * h)
        if c == 0:
            plant_d = plant_discrete(theta_plant, h, L.truth, L.pclass)     # exact ZOH of every scenario's plant
        elif jumps:
            # only the jumped rows' ZOH changes: each row's depends on its own plant alone (every
            # batched matrix exponential scales each matrix by its own norm), so scattering is exact
            jr = np.unique([b for b, _ in jumps])
            fresh = plant_discrete(theta_plant[jr], h, L.truth.take(jr) if L.truth is not None else None, L.pclass)
            plant_d = tuple(_scatter_rows(o, jr, n) for o, n in zip(plant_d, fresh))
        pay_changed = False
        defer, ahead = None, None
        if deferral is not None:
            # the refresh's due rows and the run that follows it (the same as after the refresh)
            _, every = L.engage.due(k0, s["sigma"][0], pay_last, qh is not None)
            due = np.zeros(Bn, bool)
            due[every] = True
            ahead = _chunks_to_refresh(c, sched.bounds, np.where(due, k0, pay_last), s["sigma"][0], qh is not None, h)
            defer = deferral.defer(k0, run_end(ahead), s["sigma"][0], due, s)
        if L.engage is not None:
            got = L.engage.refresh(k0, s["sigma"][0], (rst.theta_rst, rst.cur), y2rec, pay_last, pay, m2, qh, worst,
                                   defer=defer)
            if qh is None:
                pay, m2, pay_changed = got
            else:
                pay, m2, qh, pay_changed = got
        # engage_check: the run ends at the next boundary where a row's test is due (the numpy
        # runner's one-chunk runs refresh there too, so the refresh instants do not depend on
        # where a runner stops, nor on the scenarios beside it)
        n_due = _chunks_to_refresh(c, sched.bounds, pay_last, s["sigma"][0], qh is not None, h) \
            if L.engage is not None else n_chunks
        if deferral is not None:
            # the deferred refreshes the coming run could read (every one deferred now, should the
            # run differ from the one the deferral assumed)
            need = deferral.needed(k0, run_end(n_due), s)
            if ahead != n_due:
                need = np.union1d(need, np.flatnonzero(defer))
                deferral.pending[need] = False
            if need.size:
                pay, m2, qh_new = L.engage.evaluate_deferred(need, y2rec, pay, m2, qh, worst)
                qh = qh if qh is None else qh_new
                pay_changed = True
        max_chunks = chunks_allowed(n_due)
        rob_changed = stale is not None and _fresh_rob(
            rst, stale, s, L, int(sched.bounds[min(c + (1 if rob_out is not None else max_chunks), n_chunks)]) - k0)
        if c == 0 or rows.size or jumps or hold.any() or hold_prev.any() or pay_changed or rob_changed:
            P = L.params(theta_plant, rst.blocks, rst.ok, plant_d=plant_d, hold=hold, rob=rst.rob, pay=pay, m2=m2,
                         qh=qh)
            runner.load(P)
            rec = (rst.theta_rst.copy(), theta_plant.copy(), rst.ok.copy())
        # a runner that runs on through boundaries stops where the engine has something to do; a
        # held chunk's successor rebuilds P unless the runner decides the holds itself
        # engage_check refreshes its test every EVERY_S: a runner stops there at the latest
        th_before = rst.th_solved.copy() if own_ok and stale is not None else None
        # (the library stops at the re-solve of a row whose guard could engage before the run ends)
        def run_chunks():
            nonlocal stale_f
            if own_ok:
                g_thr = 0.2 * L.guard_p["g_settle"] if L.rob_needed else 0.0
                if rob_out is not None:
                    rob_out.fill(np.nan)
                    stale_f = stale.astype(float)
                return runner.run(s, c, max_chunks, rst, own=True, guard_thr=g_thr,
                                  rob=(rob_check, rob_out, stale_f) if rob_out is not None else None)
            return runner.run(s, c, max_chunks, rst)

        # a deferred refresh whose guard could have settled on the run's last step (deferral.missed):
        # the run again from the same start with its numbers
        snap = runner.snapshot(rst) if deferral is not None and deferral.pending.any() else None
        run = run_chunks()
        while snap is not None:
            missed = deferral.missed(run.state)
            if not missed.size:
                break
            pay, m2, qh_new = L.engage.evaluate_deferred(missed, y2rec, pay, m2, qh, worst)
            qh = qh if qh is None else qh_new
            runner.restore(snap, rst)
            runner.set_scalars(missed, pay=pay, m2=m2, **({} if qh is None else {"qh": qh}))
            snap = runner.snapshot(rst) if deferral.pending.any() else None
            run = run_chunks()
        s, n_run = run.state, run.n_chunks
        k1 = int(sched.bounds[c + n_run])
        if run.guard is not None:
            # a guard verdict the library changed at the boundary it stopped at (it applies the
            # re-solve itself, then returns so that the event is recorded here)
            _guard_events(events, rst.ok, run.guard, k1 * h)
            rst.ok = run.guard.copy()
        if th_before is not None:
            # the rows the library re-solved: their robust check as _apply_resolve leaves it
            again = np.any(rst.th_solved != th_before, axis=1)
            if again.any():
                rst.rob = rst.rob.copy()
                rst.rob[again] = False
                stale[again & rst.ok] = True
            if rob_out is not None:
                # the checks the library asked for (rob_check) and the rows still without one
                stale[:] = stale_f > 0.5
                known = np.isfinite(rob_out)
                if known.any():
                    rst.rob = rst.rob.copy()
                    rst.rob[known] = rob_out[known] > 0.5
        if run.hold is not None:
            hold = run.hold
        if keep_schedule:
            for _ in range(n_run):
                recorded.theta_rst.append(rec[0])
                recorded.theta_plant.append(rec[1])
                recorded.guard.append(rec[2])
                recorded.params.append(P)
                recorded.engage_worst.append(worst.copy())
        c += n_run
        if outs is not None and not alive.all():
            # a diverged row keeps stepping on its zeroed (frozen) state so the batch stays finite;
            # what that produces is not a trajectory: its series stay NaN after the divergence,
            # and metrics of the run (final estimates, ...) come from what it did before
            for n in rec_names:
                outs[n][~alive, k0:k1] = np.nan
        # divergence / garbage check at each chunk end
        bad = ~(np.all(np.isfinite(s["xp"]), axis=0) & np.all(np.isfinite(s["th"]), axis=0)
                & np.all(np.isfinite(s["xK"]), axis=0) & np.all(np.isfinite(s["xC1"]), axis=0)) | \
            (np.abs(s["xp"][0]) > settings.diverge_limit_m)
        for b in np.flatnonzero(bad & alive):
            status[b] = DIVERGED
            reasons[b] = (f"diverged at t = {k1 * h:.4g} s (|x_r| = {abs(s['xp'][0, b]):.3g} m > "
                          f"{settings.diverge_limit_m} m or non-finite state)")
            alive[b] = False
            if outs is not None:
                for n in rec_names:
                    outs[n][b, k1:] = np.nan
        if not alive.any():
            break
        if bad.any():
            for k in s:
                s[k][:, bad] = 0.0          # frozen (already reported); keeps the batch finite
    logged = runner.schedule(len(recorded.params)) if keep_schedule else None
    if logged is not None:
        recorded.params, recorded.theta_rst, recorded.guard = logged
    for b in range(Bn):
        okb = (ex[b]["ok1"] > 0.5) & (ex[b]["ok2"] > 0.5)
        starts = np.flatnonzero(~okb & np.r_[True, okb[:-1]])
        for k in starts:
            which = "LVDT" if ex[b]["ok1"][k] < 0.5 else "accelerometer"
            events[b].append({"t": k * h, "event": f"{which} sample missing or NaN: held the last valid sample, "
                              "froze the LSE, supervisor fell back to H-inf (window poisoned)"})
        events[b].sort(key=lambda ev: ev["t"])
    return BatchResult.finished(np.arange(N) * h, outs, status, reasons, events, time.perf_counter() - t0, L, s,
                                recorded if keep_schedule else None)
