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
"""

from __future__ import annotations

__all__ = ["supervisor_step", "jump_detected", "POISON"]

POISON = 1.0e3   # e_max value of a window that contained a fault (metres; >> e2)


def supervisor_step(s, e, window_end, fault, p, ops):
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
        (metres; normalizes the smooth max / comparisons).

    Returns
    -------
    dict of next rows (same keys).
    """
    a = p["a_f"]
    e_f = a * s["e_f"] + (1.0 - a) * e
    sc = p["e_scale"]
    run = ops.max(s["run"] / sc, ops.abs(e_f) / sc) * sc                 # Eq. 19 running max
    run = ops.where(fault, POISON + 0.0 * run, run)
    e_max = ops.where(window_end, run, s["e_max"])
    # Fig. 10(b) hysteresis
    below = ops.lt(e_max / sc, p["e1"] / sc)
    above = ops.lt(p["e2"] / sc, e_max / sc)
    sig_h = below + (1.0 - below - above) * s["sigma"]
    sig = ops.where(window_end, sig_h, s["sigma"])
    sig = ops.where(fault, 0.0 * sig, sig)                                  # safe reaction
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
