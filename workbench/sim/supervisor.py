"""Hybrid supervisor of Section 6.1 (Eq. 19, Fig. 10).

``e(t)`` is the LSE identification error (Eq. 5) in metres (see
:mod:`workbench.sim.mrac`), low-passed at ``error_filter_hz`` (first order,
exact ZOH). Within each window ``((k-1) t_p, k t_p]`` the running maximum of
``|e_f|`` is kept; at the window end it becomes ``e_max(k t_p)`` (Eq. 19) and
the hysteresis of Fig. 10(b) updates the switching variable
``sigma`` (0 = H-infinity, 1 = MRAC):

* ``e_max < e1`` -> sigma = 1,
* ``e_max > e2`` -> sigma = 0,
* otherwise sigma is kept.

Switching happens only at window ends, except for the documented safe
reaction: a sensor fault (NaN or dropped sample) or a tripped RST guard sets
``sigma = 0`` at once and poisons the current window (``e_max = inf``), so
MRAC can only come back after a full clean window.

Plant-jump detection (:func:`jump_detected`, drives the LSE's covariance
resetting when ``[mrac] covariance_reset``): the window's running maximum of
``|e_f|`` crosses ``e2`` while the previous window had ``e_max < e1`` (the
estimator had converged), outside a fault-poisoned window. It fires once, on
the crossing step, i.e. as soon as the window's Eq. 19 value is known to
exceed ``e2`` (the switch itself still waits for the window end).

Options beside the paper's scheme (``[supervisor]`` keys, all off
in designs/zhang2005.toml):

* ``immediate_fallback``: sigma = 0 on the step at which the window's running
  maximum of ``|e_f|`` exceeds ``e2`` (the paper waits for the window end, up to
  ``t_p`` under an MRAC built from post-jump estimates). That window's
  ``e_max > e2`` then keeps H-infinity at its end; MRAC returns only after a
  full window with ``e_max < e1`` (the Fig. 10 hysteresis, unchanged).
* ``performance_monitor`` (:func:`performance_step`): falls back when the
  payload acceleration under MRAC is worse than under H-infinity, and locks
  MRAC out until the next detected plant jump.

Beside those, two options that read the performance monitor's mean squares
(:func:`guard_step`; off unless set, and in designs/zhang2005.toml unset):

* ``hinf_guard``: the guard of the other direction. The error supervisor
  only ever leaves a bad MRAC; when H-infinity itself degrades (its measured
  x''/z'' RMS ratio, over a slow mean square of time constant ``GUARD_TIME_S`` = 2 s, above
  ``guard_ratio`` for ``guard_settle_s`` without a break: amplification,
  growth, a saturated oscillation) on a plant the estimator has identified (last
  window's ``e_max < e1``, the running one's maximum ``< e2``), with an RST that is robustly stable on the
  estimate's segment (:func:`~workbench.sim.mrac.rst_robust`) and a predicted
  MRAC ratio below H-infinity's, MRAC engages without a detected jump and the
  monitor's lockout is lifted. A guard engagement that ends locks the guard out
  until the next detected jump (no ping-pong). A guard engagement is judged by
  the performance monitor alone (:func:`guard_hold`): on a plant beyond the
  model class the identification error need not fall below e2 under MRAC
  either, and the error supervisor would end the engagement at once.
* ``engage_gate``: an error-driven engagement must be predicted to pay: two
  consecutive windows with ``e_max < e1`` (a confidence window) and the
  predicted MRAC ratio below ``engage_margin`` times H-infinity's measured one.

Options that refine those two (off unless set; docs/supervisor_guard.md):

* ``abort_predicted`` (:func:`guard_step` with ``qh``): under MRAC, H-infinity's held record is
  scaled by the change of its predicted ratio on the current estimate and spectrum
  (:mod:`workbench.sim.engage`) and set against MRAC's slow ratio since the engagement;
* ``guard_reset`` (:func:`degradation_onset`): H-infinity's degradation resets the covariance like
  a detected jump;
* ``engage_converged``: the gate's engagement needs the guard's converged estimate, waived while
  H-infinity is degraded;
* ``relock_move``: a lockout is lifted once the estimate moved that much from the one it was set
  with and settled;
* ``abort_since_jump`` (:func:`since_jump_record`): within :data:`GUARD_TIME_S` of a detected jump
  the abort's record of H-infinity is its plain ratio since the jump, not the slow one;
* ``guard_data_s`` (:func:`estimator_data`): saturation does not refuse the guard's estimate when
  the estimator ran that long unsaturated in the degraded stretch; such an engagement fires only on a
  step where the hand-over's reference conditioning stays within :data:`HANDOVER_SHARE` of the
  stroke (:func:`handover_reach`).
* ``guard_graded``: the guard's settle time graded by H-infinity's measured degradation,
  ``guard_settle_s guard_ratio^2 / rho_H`` and at least a fifth of it (``guard_reset``'s onset too);
* ``guard_relock``: the guard's lock (a guard engagement ended) lifted like ``relock_move`` lifts the
  monitor's lockout, on an estimate that moved and settled;
* ``guard_zeros`` (in :func:`~workbench.sim.step.loop_step`, the prefilter
  :func:`~workbench.sim.reference.guard_prefilter`): an engagement out of a degraded H-infinity tracks
  G_m with other zeros.

Predicted MRAC ratio: under MRAC on the identified plant ``x_r = G_m x_ref``
(Sec. 4), so the payload acceleration would be ``x'' = z'' + s^2 G_m x_ref``;
the step filters ``x_ref`` through ``s^2 G_m`` and keeps the mean square of that
prediction with the monitor's time constant. It is the ideal MRAC's isolation
on the measured disturbance, the prediction the gate sets against H-infinity's
measured one.
"""

from __future__ import annotations

import math

from workbench.sim.engage import UNSTABLE_M2

__all__ = ["ABORT_AFTER_S", "supervisor_step", "jump_detected", "performance_step", "guard_step", "guard_hold",
           "degradation_onset", "since_jump_record", "estimator_data", "handover_reach", "HANDOVER_SHARE", "POISON"]

POISON = 1.0e3   # e_max value of a window that contained a fault (metres; >> e2)
SEVERE = 4.0     # guard: H-inf's RMS ratio this many times guard_ratio needs no identified e (guard_step)
GUARD_TIME_S = 2.0   # guard: time constant of its own (slow) mean squares of x'' and z'' (guard_step)
ABORT_AFTER_S = 1.0  # abort_margin: MRAC's mean squares since the engagement are judged after this time
HANDOVER_SHARE = 0.2  # guard_data_s: the hand-over's reach (handover_reach) at most this share of the stroke


def supervisor_step(s, e, window_end, fault, p, ops, hold=None, block=None):
    """One step of the decision maker.

    Parameters
    ----------
    s : dict with rows ``e_f`` (filtered error), ``run`` (running max),
        ``e_max`` (last window's Eq. 19 value), ``sigma``.
    e : identification error at this step (metres).
    window_end : indicator, 1 on the last step of a window ``k t_p``.
    fault : indicator, 1 on a step with a sensor fault or a tripped guard.
    p : dict with ``a_f`` (filter pole e^{-2 pi f h}), ``e1``, ``e2``,
        ``lock`` (-1 hybrid, 0 H-infinity only, 1 MRAC only), ``e_scale``
        (metres; normalizes the smooth max / comparisons), optional
        ``immediate`` (immediate fallback).
    hold : optional indicator (``[mrac] rst_max_step``): the estimate moved too
        fast under MRAC; the window is marked as exceeding ``e2`` (so that
        :func:`jump_detected` sees the crossing) and sigma = 0.
    block : optional indicator (``[supervisor] robust_check``): the RST from the
        current estimate failed the robust-stability check; sigma = 0 (the window is not
        poisoned: MRAC may come in at a later window end once the check passes).

    Returns
    -------
    dict of next rows (same keys).
    """
    a = p["a_f"]
    e_f = a * s["e_f"] + (1.0 - a) * e
    sc = p["e_scale"]
    run = ops.max(s["run"] / sc, ops.abs(e_f) / sc) * sc                 # Eq. 19 running max
    if hold is not None:
        run = ops.where(hold, ops.max(run / sc, 1.001 * p["e2"] / sc) * sc, run)
    run = ops.where(fault, POISON + 0.0 * run, run)
    e_max = ops.where(window_end, run, s["e_max"])
    # Fig. 10(b) hysteresis
    below = ops.lt(e_max / sc, p["e1"] / sc)
    above = ops.lt(p["e2"] / sc, e_max / sc)
    sig_h = below + (1.0 - below - above) * s["sigma"]
    sig = ops.where(window_end, sig_h, s["sigma"])
    sig = ops.where(fault, 0.0 * sig, sig)                                  # safe reaction
    if p.get("immediate", False):
        # leave MRAC inside the window as soon as this window's Eq. 19 value is
        # known to exceed e2 (run includes this step; at a window end it is this window's e_max)
        sig = ops.where(ops.lt(p["e2"] / sc, run / sc), 0.0 * sig, sig)
    if hold is not None:
        sig = ops.where(hold, 0.0 * sig, sig)
    if block is not None:
        sig = ops.where(block, 0.0 * sig, sig)
    if p["lock"] >= 0:
        sig = 0.0 * sig + float(p["lock"])
    run = ops.where(window_end, 0.0 * run, run)
    return {"e_f": e_f, "run": run, "e_max": e_max, "sigma": sig}


def jump_detected(s, s_next, window_end, p, ops):
    """Indicator (1 on one step) of a plant-parameter jump: see the module docstring.

    ``s`` / ``s_next`` are the supervisor rows before / after :func:`supervisor_step`
    on this step (``run`` and ``e_max``), ``p`` holds ``e1``, ``e2``, ``e_scale``.
    """
    sc = p["e_scale"]
    run_new = ops.where(window_end, s_next["e_max"], s_next["run"])        # running max incl. this step
    return (ops.lt(p["e2"] / sc, run_new / sc) * ops.lt(s["run"] / sc, p["e2"] / sc)
            * ops.lt(s["e_max"] / sc, p["e1"] / sc) * ops.lt(run_new / sc, 0.5 * POISON / sc))


def performance_step(s, xdd, zdd, sigma_next, jump, p, ops):
    """Performance monitor (``[supervisor] performance_monitor``).

    Low-passed mean squares (time constant ``perf_time_s``) of the payload
    acceleration ``x''`` and of the base acceleration ``z''`` give the running
    mean-square isolation ratio ``rho = <x''^2> / <z''^2>``. While H-infinity is
    active ``q_H`` follows ``rho`` (the reference level: what H-infinity gives on
    the current plant and disturbance); under MRAC it is held. After
    ``perf_settle_s`` under MRAC, ``rho > perf_margin^2 q_H`` sets the lockout:
    sigma = 0 and MRAC stays out until :func:`jump_detected` fires (a new plant
    may favour it) - without the lockout the error-based supervisor would hand
    back to the same, worse MRAC at the next window end. An engagement that
    the error-based supervisor ends within ``perf_settle_s`` (``sigma_next = 0``)
    counts as failed and locks out too.

    Parameters
    ----------
    s : rows ``pm_x``, ``pm_z`` (mean squares), ``pm_q`` (q_H), ``pm_t`` (time under
        MRAC, s), ``pm_lock`` (indicator) and ``sigma`` (the controller active now).
    sigma_next : the decision of :func:`supervisor_step` for the next step.
    jump : :func:`jump_detected` indicator of this step.
    p : dict with ``pm_a`` (e^{-h/perf_time_s}), ``pm_margin2``, ``pm_settle``, ``h``.

    Returns
    -------
    (rows of the next step, sigma_next with the lockout applied).
    """
    a = p["pm_a"]
    mx = a * s["pm_x"] + (1.0 - a) * xdd * xdd
    mz = a * s["pm_z"] + (1.0 - a) * zdd * zdd
    rho = mx / (mz + 1e-12)
    on = s["sigma"]                                              # MRAC active on this step
    q = ops.where(on, s["pm_q"], rho)
    tm = ops.where(on, s["pm_t"] + p["h"], 0.0 * s["pm_t"])
    worse = on * ops.lt(p["pm_settle"], tm) * ops.lt(p["pm_margin2"] * q, rho)
    # an engagement the error supervisor ends within perf_settle_s failed as well (the MRAC's own
    # transient revealed the estimate error): locked out like a worse one, else it re-enters at
    # every window end with the same estimates
    # (the fall max(on - sigma_next, 0): the same 0/1 function as on (1 - sigma_next), but its smooth
    # counterpart (tune/relaxed.py) reads a held sigma of 1 - eps as no fall, where on (1 - sigma_next)
    # reads eps, which the lockout feeds back into sigma and doubles per step)
    fall = on - sigma_next
    failed = fall * ops.lt(0.0, fall) * ops.lt(tm, p["pm_settle"]) if p.get("pm_failed", True) else 0.0 * on
    worse = worse + failed - worse * failed
    lock = ops.where(jump, 0.0 * s["pm_lock"], s["pm_lock"])   # a detected jump resets the lockout ...
    lock = lock + worse - lock * worse                          # ... unless this step sets it (OR)
    # the lockout acts through lt(0.5, lock): the same for a 0/1 lock; in the smooth set a partial
    # lock (a soft "failed" at a window end's neighbour step) would otherwise scale sigma by
    # (1 - lock) on every step of every later engagement until a jump
    sig = ops.where(ops.lt(0.5, lock), 0.0 * sigma_next, sigma_next)
    return {"pm_x": mx, "pm_z": mz, "pm_q": q, "pm_t": tm, "pm_lock": lock}, sig


def guard_step(s, pm, sigma_next, e_max_next, run_next, jump, rob, xdd, zdd, xdd_pred, sat, win_end, th, pay, m2, p, ops,
               qh=None):
    """The guard against a degrading H-infinity and the engagement gate (module docstring).

    Runs after :func:`performance_step` on the same step.

    Parameters
    ----------
    s : rows of this step: ``sigma`` (active now), ``e_max`` (the last finished window's Eq. 19
        value, i.e. at a window end the one before the window that ends now), ``g_h`` (time under
        H-infinity, s), ``g_on`` (the MRAC now active was engaged by the guard), ``g_lock``,
        ``g_m`` (mean square of the predicted payload acceleration), ``g_x2``, ``g_z2`` (the
        guard's slow mean squares of x'' and z'', time constant :data:`GUARD_TIME_S`; H-infinity
        counts as degraded only after that time into the run), ``g_t`` (time since the start).
    pm : rows of the next step from :func:`performance_step` (``pm_x``, ``pm_z``, ``pm_lock``).
    sigma_next : the decision after the performance monitor. e_max_next, run_next : this step's
        Eq. 19 row and running maximum (:func:`supervisor_step`).
    jump : :func:`jump_detected` indicator. rob : 1 where the RST is robustly stable.
    xdd, zdd : payload and base accelerations of this step.
    xdd_pred : predicted payload acceleration under an ideal MRAC, ``z'' + s^2 G_m x_ref``.
    p : ``pm_a``, ``g_a`` (e^{-h/GUARD_TIME_S}), ``h``, ``e1``, ``e2``, ``e_scale``, ``guard`` / ``gate`` (bool),
        ``g_ratio2`` (guard_ratio^2), ``g_settle``, ``g_margin2`` (engage_margin^2). With ``guard_data_s``
        (``g_data > 0``) also ``g_hand`` (metres), ``g_lamh`` (lambda h) and ``g_dpole`` (bool) for the
        hand-over test (:func:`handover_reach`), and rows ``g_nd`` (:func:`estimator_data`), ``rM`` (the
        last step's latent r_M) and ``rM_now`` (this step's) in ``s``. ``g_graded`` (bool): guard_graded.
        ``g_relock`` (bool, with ``relock``): guard_relock, row ``g_gt`` (the estimate held at the
        guard's lock) in ``s``.
    qh : ``[supervisor] abort_predicted``: H-infinity's predicted mean-square ratio on the current
        estimate and spectrum (:meth:`~workbench.sim.engage.EngagePredictor.hinf_ms`; rows ``g_qp``,
        ``g_lx``, ``g_lz`` in ``s`` then), or None.

    Returns
    -------
    (rows ``g_h``, ``g_on``, ``g_lock``, ``g_m``, ``g_x2``, ``g_z2``, ``g_t`` of the next step,
    ``pm_lock``, sigma_next). The monitor's reference ``pm_q`` at a guard engagement is H-inf's
    fast ratio of that step (:func:`performance_step`).

    Notes
    -----
    abort_predicted: under MRAC, with ``q_H`` H-infinity's record held at the engagement, ``p_0`` and
    ``p(t)`` its predicted ratio then and now, and ``rho_L`` MRAC's slow (:data:`GUARD_TIME_S`)
    mean-square ratio since the engagement (both mean squares start at 0 there, so the ratio carries
    no H-infinity data): from :data:`ABORT_AFTER_S` on, ``rho_L > abort_margin^2 q_H p(t) / p_0``
    falls back and locks MRAC out until a detected jump. The prediction follows a plant that changed
    under MRAC (a jump too small for the error supervisor to see) and a disturbance that changed;
    the measured record ``q_H`` carries what the model does not (a truth plant beyond it).

    With ``rho_H = <x''^2>/<z''^2>`` (measured, H-infinity active; the guard's degradation test also
    needs the slow ratio, time constant :data:`GUARD_TIME_S`, above ``guard_ratio^2`` unless severe)
    and ``rho_M = <x''_pred^2>/<z''^2>``:
    gate: an engagement ``sigma: 0 -> 1`` at a window end passes only if the window before also had
    ``e_max < e1`` and ``rho_M < engage_margin^2 rho_H``; guard: with H-infinity active and
    ``rho_H > guard_ratio^2`` for more than ``guard_settle_s`` without a break, the last window's
    ``e_max < e1``, the running window's maximum ``< e2`` (waived, and the settle time cut to a
    fifth, when ``rho_H > SEVERE^2 guard_ratio^2``: saturation freezes the LSE, and the
    oscillation grows), ``rob`` and ``rho_M < rho_H``:
    sigma = 1 and the monitor's lockout is cleared.
    """
    a, sc, b = p["pm_a"], p["e_scale"], p["g_a"]
    g_m = a * s["g_m"] + (1.0 - a) * xdd_pred * xdd_pred
    den = pm["pm_z"] + 1e-12
    rho_h, rho_m = pm["pm_x"] / den, g_m / den
    # the guard's own slow mean squares (GUARD_TIME_S): the monitor's 0.25 s ones swing above 1.2
    # for half a second on a 1 Hz band where H-inf isolates on average
    g_x = b * s["g_x2"] + (1.0 - b) * xdd * xdd
    g_z = b * s["g_z2"] + (1.0 - b) * zdd * zdd
    rho_slow = g_x / (g_z + 1e-12)
    g_t = s["g_t"] + p["h"]                 # time since the start: the slow mean squares warm up first
    # saturation in the running window (g_sr) and in the last finished one (g_sw)
    g_sr = s["g_sr"] + sat - s["g_sr"] * sat
    g_sw_next = ops.where(win_end, g_sr, s["g_sw"])
    g_sr_next = ops.where(win_end, 0.0 * g_sr, g_sr)
    # the estimate's largest relative move since the last window end (th is in units of theta_s)
    g_dv = ops.abs(th[0:1] - s["g_th"][0:1])
    for i in range(1, th.shape[0]):
        g_dv = ops.max(g_dv, ops.abs(th[i:i + 1] - s["g_th"][i:i + 1]))
    g_cv_next = ops.where(win_end, ops.lt(g_dv, p["g_conv"]), s["g_cv"])
    g_th_next = ops.where(win_end, th, s["g_th"])
    on = s["sigma"]
    sig, lock = sigma_next, pm["pm_lock"]
    live = {}
    # the last finished window's plain mean-square ratio (sums over the window t_p): an exponential
    # mean square keeps a saturated transient's x''^2 (1e4 x the steady one) for many of its time
    # constants (the 0.25 s ratio still read 68 1.3 s after one ended), a window forgets it
    w_x = s["g_wx"] + xdd * xdd
    w_z = s["g_wz"] + zdd * zdd
    q_win = ops.where(win_end, w_x / (w_z + 1e-12), s["g_wq"])
    w_x, w_z = ops.where(win_end, 0.0 * w_x, w_x), ops.where(win_end, 0.0 * w_z, w_z)
    rho_rec = ops.min(rho_h, q_win)             # H-inf's record: the fast ratio or the last window's
    if p["gate"]:
        confident = ops.lt(s["e_max"] / sc, p["e1"] / sc)
        pays = ops.lt(rho_m, p["g_margin2"] * rho_rec)
        if p.get("check", False):       # engage_check: the RST beats H-inf on the estimate's segment
            pays = pays * pay
        if p.get("gate_conv", False):
            # engage_converged: the guard's convergence test for the gate too. An undetected jump (its
            # error between e1 and e2) leaves the covariance as it was and the estimate crawls to the
            # new plant at the forgetting's pace, with e below e1 all along: an RST solved on the way
            # is re-solved under MRAC as the estimate moves, and each re-solve is a transient. Waived
            # while H-inf is degraded (the guard's test: settled, the slow ratio above guard_ratio^2):
            # there every window of waiting costs more than a re-solve's transient
            conv = ops.lt(g_dv, p["g_conv"]) * s["g_cv"] * (1.0 - s["g_sw"]) * (1.0 - g_sr)
            waive = ops.lt(p["g_settle"], s["g_h"]) * ops.lt(p["g_ratio2"], rho_slow)
            pays = pays * (conv + waive - conv * waive)
        # the gate refuses the rise of sigma only: sigma_next - (1 - ok) max(sigma_next - on, 0), the
        # same 0/1 function as where((1 - on) sigma_next, sigma_next ok, sigma_next), written so
        # that its smooth counterpart (tune/relaxed.py) blocks a partial engagement (the where form
        # passes sigma_next (1 - sigma_next) of an engagement it refuses, which the monitor latches
        # as a failed one) and leaves a held sigma alone (a product with on would square it per step);
        # max(x, 0) as x lt(0, x), exactly 0 at x = 0 in the smooth set too (softplus is log 2 / k there)
        rise = sigma_next - on
        sig = sigma_next - (1.0 - confident * pays) * rise * ops.lt(0.0, rise)
    # time H-infinity has been active AND degraded without a break (a short transient does not count)
    # degraded: the fast ratio above guard_ratio for the settle time AND the slow ratio above it too,
    # or the fast one severely above it (a growing oscillation is acted on before the slow mean
    # squares catch up)
    severe = ops.lt(SEVERE * SEVERE * p["g_ratio2"], rho_h)
    slow_bad = ops.lt(p["g_ratio2"], rho_slow) * ops.lt(GUARD_TIME_S, g_t)
    bad_h = (1.0 - on) * ops.lt(p["g_ratio2"], rho_h)
    # the stretch goes on while lt(0.5, bad_h): for a 0/1 bad_h the same function as bad_h, but its
    # smooth counterpart (tune/relaxed.py) reads H-inf active with a blended sigma of 0.02 (a near-tie
    # engagement) as active, where where(bad_h, ...) kept 0.98 of the time per step and g_h settled at
    # 0.98 h / 0.02 = 25 ms, so the guard could never settle (estimator_data: the same)
    g_h = ops.where(ops.lt(0.5, bad_h), s["g_h"] + p["h"], 0.0 * s["g_h"])
    # g_data_on: the option is on (the relaxed tuning model sets it: its g_data is a symbol)
    data_on = p["g_data_on"] if "g_data_on" in p else p.get("g_data", 0.0) > 0.0
    if data_on:
        live = dict(live, g_nd=estimator_data(s["g_nd"], bad_h, sat, p["h"], ops))
    g_lock = ops.where(jump, 0.0 * s["g_lock"], s["g_lock"])
    g_on = s["g_on"]
    # abort_margin: an engagement is ended (and MRAC locked out until a detected jump) once MRAC's
    # slow ratio exceeds abort_margin x H-inf's slow ratio held at the engagement: the monitor's
    # perf_margin compares 0.25 s mean squares, too noisy for a margin near 1, and lets an MRAC
    # a few per cent worse than H-inf run on
    # H-inf's record held at the engagement: the smaller of its fast and slow ratios (the slow one
    # still carries a post-jump transient for seconds, the fast one swings); MRAC's: the plain mean
    # squares since the engagement (its switching transient counts), judged after ABORT_AFTER_S
    rec_slow = rho_slow
    if p.get("abort_jump", False):
        # abort_since_jump: within GUARD_TIME_S of a detected jump the slow ratio still averages the
        # pre-jump plant's isolation; H-inf's plain ratio since the jump replaces it (since_jump_record)
        rec_slow, jrows = since_jump_record(s, jump, on, xdd, zdd, rho_slow, p["h"], ops)
        live = dict(live, **jrows)
    g_q = ops.where(on, s["g_q"], ops.min(rec_slow, rho_rec))
    c_x = on * (s["g_cx"] + xdd * xdd)
    c_z = on * (s["g_cz"] + zdd * zdd)
    # abort_on: the option is on (the relaxed tuning model sets it: its abort2 is a symbol)
    if p.get("abort_on", None) if "abort_on" in p else p.get("abort2", 0.0) > 0.0:
        worse = on * ops.lt(ABORT_AFTER_S, pm["pm_t"]) * ops.lt(p["abort2"] * g_q * c_z, c_x)
        sig = ops.where(worse, 0.0 * sig, sig)
        lock = lock + worse - lock * worse
    if qh is not None:
        # abort_predicted: H-inf's record held at the engagement, scaled by the change of its predicted
        # ratio since then (the plant estimate and the spectrum moved), against MRAC's slow ratio since
        # the engagement; a prediction not yet available (UNSTABLE_M2) never aborts
        qp = ops.where(on, s["g_qp"], qh)
        l_x = on * (b * s["g_lx"] + (1.0 - b) * xdd * xdd)
        l_z = on * (b * s["g_lz"] + (1.0 - b) * zdd * zdd)
        known = ops.lt(qh, 0.5 * UNSTABLE_M2) * ops.lt(qp, 0.5 * UNSTABLE_M2)
        # a < b as (a - b) / (a + b) < 0 (a, b >= 0: the same 0/1 function, the sign of a float
        # difference is exact): the smooth lt then has the width 1/k relative to the mean squares,
        # whatever the disturbance's amplitude (the products of three mean squares span decades)
        rec, live_ms = p["abort2"] * g_q * qh * l_z, l_x * qp
        worse = (on * known * ops.lt(ABORT_AFTER_S, pm["pm_t"])
                 * ops.lt((rec - live_ms) / (rec + live_ms + 1e-300), 0.0 * rec))
        sig = ops.where(worse, 0.0 * sig, sig)
        lock = lock + worse - lock * worse
        live = dict(live, g_qp=qp, g_lx=l_x, g_lz=l_z)
    if p["guard"]:
        # a guard engagement that ends (monitor, error supervisor or a fault) locks the guard out
        ended = g_on * (on - sig) * ops.lt(0.0, on - sig)     # on (1 - sig) as the fall (performance_step)
        g_lock = g_lock + ended - g_lock * ended
        if p.get("g_relock", False):
            # guard_relock: the guard's lock (a guard engagement ended) is lifted like the monitor's
            # lockout under relock_move: once the estimate moved more than relock_move from the one held
            # when the lock was set and settled, H-inf active. The lock otherwise waits for a detected
            # jump, and a jump under MRAC that ended the engagement is seen before the lock is set
            # (held-out validate-0126-out: H-inf alone at 23 x for the 7 s after it, the guard locked)
            g_rise = ops.lt(0.5, g_lock) - ops.lt(0.5, s["g_lock"])
            g_gt = ops.where(g_rise * ops.lt(0.0, g_rise), th, s["g_gt"])
            g_gm = ops.abs(th[0:1] - g_gt[0:1])
            for i in range(1, th.shape[0]):
                g_gm = ops.max(g_gm, ops.abs(th[i:i + 1] - g_gt[i:i + 1]))
            still = ops.lt(g_dv, p["g_conv"]) * s["g_cv"] * (1.0 - s["g_sw"]) * (1.0 - g_sr)
            g_lock = ops.where((1.0 - on) * ops.lt(0.5, g_lock) * ops.lt(p["relock"], g_gm) * still, 0.0 * g_lock, g_lock)
            live = dict(live, g_gt=g_gt)
        # identified: the last finished window below e1 and the running one still below e2
        # converged: the estimate moved less than guard_converged (relative) over the last finished
        # window and so far in the running one, and the estimator ran through both (the LSE freezes
        # while the amplifier saturates: a still estimate there is the pre-jump one, and MRAC on it
        # ran into the stroke limit); e need not fall below e1 on a plant beyond the model class
        ident = ops.lt(g_dv, p["g_conv"]) * s["g_cv"] * (1.0 - s["g_sw"]) * (1.0 - g_sr)
        if data_on:
            # guard_data_s: saturation does not refuse the estimate by itself where the estimator has
            # run (unsaturated steps) for guard_data_s within this degraded stretch (estimator_data)
            unsat = (1.0 - s["g_sw"]) * (1.0 - g_sr)
            fed = ops.lt(p["g_data"], s["g_nd"])
            # ... and only on a step where the H-inf -> MRAC reference conditioning, continued from the
            # latent r_M and its rate, stays within HANDOVER_SHARE of the stroke: in a saturated
            # oscillation r_M swings at ~1 m/s, and the double-pole continuation of that rate carried
            # r_in (and x_r after it) 40 mm off in 0.1 s, past the stroke limit (handover_reach)
            if "rM_now" in s:
                reach = handover_reach(s["rM_now"], s["rM"], p["g_lamh"], p["g_dpole"], ops)
                fed = fed * ops.lt(reach / p["g_hand"], 1.0)
            ident = ops.lt(g_dv, p["g_conv"]) * s["g_cv"] * (unsat + fed - unsat * fed)
        # a severe degradation (growth into saturation) is acted on after a fifth of the settle time
        settled = ops.lt(p["g_settle"], g_h) + severe * ops.lt(0.2 * p["g_settle"], g_h)
        if p.get("g_graded", False):
            # guard_graded: the settle time graded by the measured degradation, from guard_settle_s at
            # the threshold to a fifth of it at 5 x the threshold in mean square and beyond (g_h rho_H
            # above guard_settle_s guard_ratio^2; the fifth is the floor the engine's robust check
            # relies on): an H-inf that measures twice as bad needs half the time as evidence
            settled = settled + ops.lt(0.2 * p["g_settle"], g_h) * ops.lt(p["g_settle"] * p["g_ratio2"], g_h * rho_h)
        settled = ops.lt(0.5, settled)
        fire = ((1.0 - sig) * bad_h * settled * (slow_bad + severe - slow_bad * severe) * ident * rob
                * (1.0 - g_lock) * ops.lt(rho_m, rho_h))
        if p.get("check", False):       # engage_check: the RST's worst predicted ratio on the segment too
            fire = fire * ops.lt(m2, rho_h)
        sig = ops.where(fire, 0.0 * sig + 1.0, sig)
        lock = ops.where(fire, 0.0 * lock, lock)
        g_on = ops.where(fire, 0.0 * g_on + 1.0, g_on * sig)
    # relock_on: the option is on (the relaxed tuning model sets it: its relock is a symbol)
    if p.get("relock_on", None) if "relock_on" in p else p.get("relock", 0.0) > 0.0:
        # relock_move: a lockout (a failed or aborted engagement) is a verdict on the estimate it was
        # made with; it is lifted once the estimate has moved more than relock_move (relative, any
        # coefficient) from the one held when the lockout was set, and the move has settled (the
        # guard's convergence test), so a retry bets on new information, never on the same estimate
        # the lockout in force is lt(0.5, lock) (performance_step); the estimate is held on its rise,
        # max(in force now - in force before, 0), and only a lockout in force is lifted: on 0/1 locks
        # the same functions as lock (1 - lock_before) and lock, but in the smooth set
        # (tune/relaxed.py) a partial lock (a soft abort on the step it fired) blended the held
        # estimate with its initial 0 and the lift then cleared the lock at once, and a held lock of
        # 1 - eps dragged the held estimate along with the current one, so the lockout never lifted
        force = ops.lt(0.5, lock)
        rise = force - ops.lt(0.5, s["pm_lock"])
        rising = rise * ops.lt(0.0, rise)
        g_lt = ops.where(rising, th, s["g_lt"])
        g_mv = ops.abs(th[0:1] - g_lt[0:1])
        for i in range(1, th.shape[0]):
            g_mv = ops.max(g_mv, ops.abs(th[i:i + 1] - g_lt[i:i + 1]))
        settled_est = ops.lt(g_dv, p["g_conv"]) * s["g_cv"] * (1.0 - s["g_sw"]) * (1.0 - g_sr)
        lift = (1.0 - on) * force * ops.lt(p["relock"], g_mv) * settled_est
        lock = ops.where(lift, 0.0 * lock, lock)
        live = dict(live, g_lt=g_lt)
    return ({"g_h": g_h, "g_on": g_on, "g_lock": g_lock, "g_m": g_m, "g_x2": g_x, "g_z2": g_z, "g_t": g_t,
             "g_sr": g_sr_next, "g_sw": g_sw_next, "g_th": g_th_next, "g_cv": g_cv_next, "g_q": g_q, "g_cx": c_x,
             "g_cz": c_z, "g_wx": w_x, "g_wz": w_z, "g_wq": q_win, **live}, lock, sig)


def guard_hold(s, sigma_next, force_out, ops):
    """Keep a guard engagement against the error supervisor (module docstring).

    ``s`` rows ``sigma``, ``g_on``; ``sigma_next`` from :func:`supervisor_step`; ``force_out``
    the indicator of a sensor fault or a tripped RST guard (those still end it; an estimate held
    for moving too fast, ``[mrac] rst_max_step``, keeps the RST the guard checked). Applied before :func:`performance_step`, which then judges the
    engagement by the payload acceleration alone.
    """
    keep = s["sigma"] * s["g_on"] * (1.0 - force_out)
    return ops.where(keep, 0.0 * sigma_next + 1.0, sigma_next)


def degradation_onset(s, p, ops):
    """``[supervisor] guard_reset``: H-infinity's degradation counted as a detected plant jump.

    The error supervisor detects a jump only when the identification error crosses ``e2`` right
    after a converged window; a jump whose error stays between ``e1`` and ``e2`` goes unseen, the
    covariance is not reset and the estimator re-converges at the forgetting's pace (5 s), while
    the guard waits for a converged estimate. A controller that isolated on the plant before and
    now amplifies is itself evidence that the plant changed. The indicator is 1 on the first step of
    a degraded stretch at which the guard's degradation test holds (``s`` rows of this step:
    ``sigma``, ``g_h`` time degraded, ``g_x2``, ``g_z2``, ``g_t``, ``g_rs`` the latch of this stretch):
    H-infinity active, degraded for ``guard_settle_s`` with the slow ratio above ``guard_ratio^2``
    too (after its warm-up). The loop resets the covariance on it (``[mrac] covariance_reset``) as on a
    detected jump; it lifts no lockout (a failed guard engagement would be retried at every degraded
    stretch). Returns ``(onset, g_rs)``, the latch carried until the stretch ends (``g_h`` back to 0).
    """
    slow = s["g_x2"] / (s["g_z2"] + 1e-12)
    settled = ops.lt(p["g_settle"], s["g_h"])
    if p.get("g_graded", False):
        # guard_graded: the onset on the guard's graded settle time (guard_step), on the monitor's fast ratio
        rho_h = s["pm_x"] / (s["pm_z"] + 1e-12)
        settled = ops.lt(0.5, settled + ops.lt(0.2 * p["g_settle"], s["g_h"])
                         * ops.lt(p["g_settle"] * p["g_ratio2"], s["g_h"] * rho_h))
    bad = ((1.0 - s["sigma"]) * settled * ops.lt(p["g_ratio2"], slow)
           * ops.lt(GUARD_TIME_S, s["g_t"]))
    onset = bad * (1.0 - s["g_rs"])
    # the latch is g_rs OR bad (the same 0/1 function as g_rs OR onset, since onset = bad AND NOT
    # g_rs); in the smooth set OR(g_rs, onset) = 1 - g_rs (1 - g_rs) only creeps to 1, and the onset
    # 1 - g_rs went on resetting the covariance in part on every step of the stretch (summed: 6
    # resets over 0.3 s at k = 3e3). The stretch goes on while g_h > 0; g_h is 0 or a multiple of h,
    # so the test is g_h > h / 2 (the same 0/1 function), whose smooth counterpart is 0 at g_h = 0
    # (lt(0, 0) reads 1/2 there)
    return onset, (s["g_rs"] + bad - s["g_rs"] * bad) * ops.lt(0.5 * p["h"], s["g_h"])


def since_jump_record(s, jump, on, xdd, zdd, rho_slow, h, ops):
    """``[supervisor] abort_since_jump``: H-infinity's slow record, corrected after a detected jump.

    The abort's record of H-infinity (:func:`guard_step`) is the smaller of its fast ratio and its
    slow one (time constant :data:`GUARD_TIME_S`). Within that time of a detected jump the slow mean
    squares still average the plant before it: where H-infinity isolated well before the jump and
    amplifies after it, the record is the old plant's, and an MRAC that beats H-infinity on the new
    plant is aborted (independent scenario ind-028: held record 0.36 in mean square, H-infinity's
    fast ratio 1.03, MRAC 0.59; the abort and its hand-over cost 1.06 x H-infinity alone over the
    run). With ``t_j`` the time since the last detected jump and the plain sums of ``x''^2``,
    ``z''^2`` over the steps H-infinity was active since it,

        rho_slow' = sum x''^2 / sum z''^2   if t_j < GUARD_TIME_S,   rho_slow otherwise.

    Rows of ``s``: ``g_jx``, ``g_jz`` (the sums), ``g_jt`` (``t_j``). Returns ``(rho_slow', rows)``.
    """
    keep = 1.0 - jump
    j_x = keep * s["g_jx"] + (1.0 - on) * xdd * xdd
    j_z = keep * s["g_jz"] + (1.0 - on) * zdd * zdd
    j_t = keep * s["g_jt"] + h
    fresh = ops.lt(j_t, GUARD_TIME_S) * ops.lt(0.0, j_z)
    return ops.where(fresh, j_x / (j_z + 1e-12), rho_slow), {"g_jx": j_x, "g_jz": j_z, "g_jt": j_t}


def estimator_data(g_nd, bad_h, sat, h, ops):
    """``[supervisor] guard_data_s``: the time the estimator ran within the current degraded stretch.

    The guard's convergence test refuses any estimate made while the amplifier saturated (the LSE
    is frozen on saturated steps, and a still estimate may be the pre-jump one). Where H-infinity
    grows into a saturated oscillation, every window is refused and the guard never acts, though
    the LSE runs on the unsaturated half of each period (the delay truth plant after a jump to
    (0.6 a1, 0.6 a2, 1.4 b): saturated 49 % of the time, the estimate settled with a1 14-19 % high
    and a2, b on the truth). The count below, of unsaturated steps since H-infinity began degrading (reset when the
    stretch ends), is the alternative to the saturation clauses: the estimate must be settled (the
    guard's ``guard_converged`` test) AND either unsaturated windows or at least ``guard_data_s`` of
    data from the degraded plant, so a frozen pre-jump estimate (no unsaturated step since) is
    still refused:

        g_nd[k+1] = (g_nd[k] + h (1 - sat[k])) if H-inf active and degraded else 0.
    """
    return ops.where(ops.lt(0.5, bad_h), g_nd + h * (1.0 - sat), 0.0 * g_nd)     # lt(0.5, .): see g_h


def handover_reach(r_now, r_prev, lam_h, double_pole, ops):
    """A bound on ``|r_M|`` over the H-infinity -> MRAC reference conditioning started on this step.

    At the switch the latent ``r_M`` (:mod:`workbench.sim.bumpless`) is continued by the conditioning
    of ``[bumpless] conditioning_to_mrac``; ``r_in = x_ref + r_M`` is what the MRAC then tracks, so the
    bound is the extra stroke the hand-over asks for. With ``a = e^{-lambda h}``, ``r_0`` this step's
    ``r_M`` and ``r_{-1}`` the last one's, the double pole ``r[n] = 2 a r[n-1] - a^2 r[n-2]`` is
    ``r[n] = (r_0 + c n) a^n`` with ``c = r_0 - a r_{-1}``, and ``max_n n a^n <= 1 / (e lambda h)``:

        |r[n]| <= |r_0| + |r_0 - a r_{-1}| / (e lambda h);

    the single pole ``r_0 a^n`` gives ``|r_0|``.
    """
    if not double_pole:
        return ops.abs(r_now)
    a = math.exp(-lam_h)
    return ops.abs(r_now) + ops.abs(r_now - a * r_prev) / (math.e * lam_h)
