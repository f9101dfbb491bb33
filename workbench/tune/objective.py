"""Cost of one scenario evaluation, from the simulator's metrics.

Definition
----------
For one scenario simulated with the hybrid controller (Secs. 6-7)::

    cost = rms_ratio
         + bump_weight             * sum_k |u(t_k+) - u(t_k-)| / u_sat
         + wrong_controller_weight * T_wrong / T

* ``rms_ratio``: ‖ẍ_isolated‖₂ / ‖z̈‖₂ over the simulator's metric window
  (the paper's acceleration RMS ratio, NOTES.md §4). Lower is better; 1 is
  "no isolation".
* the bump term: the plant-input jump at every supervisor switch t_k,
  normalised by the saturation limit ``u_sat`` ([plant].saturation_v). With
  working bumpless transfer (Sec. 7) it is near zero.
* ``T_wrong``, the time on the wrong controller. Let θ(t) = [a1, a2, b](t)
  be the true plant parameters (piecewise constant, Eq. 7 with jumps) and
  θ̂(t) the LSE estimates (Eqs. 4-6). The estimates are *converged* at t when
  ``max_i |θ̂_i(t) − θ_i(t)| / |θ_i(t)| <= convergence_tol``. The oracle
  choice is σ*(t) = MRAC when converged, H∞ otherwise (the premise of
  Sec. 6: MRAC performs well only after parameter convergence, H∞ is the
  safe choice before). Then ::

      T_wrong = |{t : σ(t) = MRAC and not converged(t)}|      (mrac_unconverged_s)
              + |{t : σ(t) = H∞   and converged(t)}|           (hinf_converged_s)

  and ``T`` is the scenario duration, so the term is a fraction in [0, 1].
  No grace period is given: the detection delay the windowing period t_p
  causes (Eq. 19 decides only at window ends) is exactly part of what is
  being traded off.
* a simulation that failed (status other than ``"ok"``, e.g. the
  simulator's stroke-limit divergence, or a non-finite RMS ratio) costs
  ``failure_cost``, and a live run's cost is capped at ``failure_cost``:
  failing is never cheaper than any run that stays alive, and one
  pathological scenario cannot dominate a mean without bound.

If the simulator does not return the time series needed for ``T_wrong``
(σ, θ̂, θ), the term is 0 and ``wrong_time_available`` is False in the
breakdown, so that a report can say so.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from workbench.errors import OK

__all__ = ["CostWeights", "wrong_controller_time", "cost", "metrics_from_result", "theta_true_from_events", "lookup"]


@dataclass(frozen=True)
class CostWeights:
    """Weights of the objective (from the ``[tuning]`` section)."""

    bump_weight: float = 1.0
    wrong_controller_weight: float = 0.5
    failure_cost: float = 20.0
    convergence_tol: float = 0.1
    saturation_v: float = 5.0

    @classmethod
    def from_spec(cls, spec, design) -> "CostWeights":
        return cls(bump_weight=spec.bump_weight, wrong_controller_weight=spec.wrong_controller_weight,
                   failure_cost=spec.failure_cost, convergence_tol=spec.convergence_tol,
                   saturation_v=float(design.plant.saturation_v))


def wrong_controller_time(t, sigma, theta_hat, theta_true, tol: float) -> dict:
    """Time on the wrong controller (see the module docstring).

    Parameters
    ----------
    t : (n,) array
        Sample times, increasing.
    sigma : (n,) array
        1 (or True) where the MRAC is active, 0 where H∞ is.
    theta_hat, theta_true : (n, 3) arrays
        Estimated and true [a1, a2, b].
    tol : float
        Relative convergence tolerance.

    Returns
    -------
    dict
        ``mrac_unconverged_s``, ``hinf_converged_s``, ``wrong_s``,
        ``duration_s``, ``wrong_fraction``.
    """
    t = np.asarray(t, dtype=float)
    sig = np.asarray(sigma).astype(float) > 0.5
    th = np.asarray(theta_hat, dtype=float)
    tr = np.asarray(theta_true, dtype=float)
    if th.shape != tr.shape or th.shape[0] != t.shape[0] or sig.shape[0] != t.shape[0]:
        raise ValueError(f"shape mismatch: t {t.shape}, sigma {sig.shape}, theta_hat {th.shape}, "
                         f"theta_true {tr.shape}")
    if t.size < 2:
        return dict(mrac_unconverged_s=0.0, hinf_converged_s=0.0, wrong_s=0.0, duration_s=0.0,
                    wrong_fraction=0.0)
    rel = np.max(np.abs(th - tr) / np.abs(tr), axis=1)
    conv = rel <= tol
    conv &= np.all(np.isfinite(th), axis=1)
    # left-endpoint rule: sample i holds over [t_i, t_{i+1})
    dt = np.diff(t)
    s, c = sig[:-1], conv[:-1]
    mu = float(np.sum(dt[s & ~c]))
    hc = float(np.sum(dt[~s & c]))
    T = float(t[-1] - t[0])
    return dict(mrac_unconverged_s=mu, hinf_converged_s=hc, wrong_s=mu + hc, duration_s=T,
                wrong_fraction=(mu + hc) / T if T > 0 else 0.0)


def theta_true_from_events(t, events, theta_nominal) -> np.ndarray:
    """The true [a1, a2, b](t) from the simulator's ``"plant jump"`` events.

    The plant starts at ``theta_nominal`` (the design's [plant]) and takes
    each event's ``theta`` from the event time ``t`` on (the simulator logs
    the time it actually applied the jump).
    """
    t = np.asarray(t, dtype=float)
    th = np.tile(np.asarray(theta_nominal, dtype=float), (t.size, 1))
    jumps = sorted((float(e["t"]), e["theta"]) for e in (events or [])
                   if isinstance(e, dict) and e.get("event") == "plant jump" and "theta" in e)
    for tj, theta in jumps:
        th[t >= tj - 1e-12] = np.asarray(theta, dtype=float)
    return th


def cost(metrics: dict, weights: CostWeights) -> dict:
    """Scalar cost and its breakdown for one evaluation.

    Parameters
    ----------
    metrics : dict
        As returned by :func:`metrics_from_result`: ``status``,
        ``rms_ratio``, ``control_jumps_v`` (list), and optionally
        ``wrong_fraction`` (with ``wrong_time_available``).
    weights : CostWeights

    Returns
    -------
    dict
        ``cost`` (capped at ``failure_cost``), ``cost_uncapped`` (the same
        sum without the cap; None for a failed run) plus ``rms_ratio``,
        ``bump``, ``wrong_fraction``, ``n_switches``, ``max_control_jump_v``
        (largest plant-input jump at a switch), ``failed``: all JSON-safe
        floats/ints/bools.
    """
    status = metrics.get("status", OK)
    rms = metrics.get("rms_ratio", math.nan)
    rms = math.nan if rms is None else float(rms)
    jumps = [abs(float(x)) for x in (metrics.get("control_jumps_v") or [])]
    bump = float(sum(jumps)) / weights.saturation_v
    wf = metrics.get("wrong_fraction")
    wf_ok = wf is not None and math.isfinite(float(wf))
    wf = float(wf) if wf_ok else 0.0
    failed = status != OK or not math.isfinite(rms) or not math.isfinite(bump)
    if failed:
        c = float(weights.failure_cost)
        cu = None
    else:
        cu = rms + weights.bump_weight * bump + weights.wrong_controller_weight * wf
        c = min(cu, float(weights.failure_cost))
    return dict(cost=c, cost_uncapped=cu, rms_ratio=rms if math.isfinite(rms) else None,
                bump=bump if math.isfinite(bump) else None,
                wrong_fraction=wf, wrong_time_available=bool(wf_ok), n_switches=len(jumps),
                max_control_jump_v=float(max(jumps)) if jumps and math.isfinite(max(jumps)) else 0.0,
                failed=bool(failed), status=str(status))


def lookup(obj, *names, default=None):
    """The first of ``names`` that ``obj`` has, as a mapping key or an attribute.

    The simulator's results keep metrics in a ``metrics`` mapping and time
    series in ``series``; this accepts either place and the older names.
    """
    for n in names:
        if isinstance(obj, dict) and n in obj:
            return obj[n]
        if hasattr(obj, n):
            return getattr(obj, n)
    return default


def metrics_from_result(result, weights: CostWeights, theta_nominal=None) -> dict:
    """Extract the objective's inputs from a simulator result.

    Tolerant of where the simulator keeps things: a ``metrics`` mapping or
    attributes on the result, and time series either on the result or in
    ``result.series`` / ``result.signals``. When the result has no true
    parameter series, it is rebuilt from ``result.events`` ("plant jump")
    starting at ``theta_nominal``.
    """
    m = lookup(result, "metrics", default=None) or {}
    src = [m, result]

    def pick(*names):
        for s in src:
            v = lookup(s, *names)
            if v is not None:
                return v
        return None

    status = pick("status")
    status = OK if status in (None, True, OK, "OK", "success") else str(status)
    rms = pick("rms_ratio", "acceleration_rms_ratio")
    jumps = pick("control_jump_at_switch_v", "control_jumps_v", "control_jumps", "switch_jumps_v",
                 "switch_control_jumps", "u_jumps")
    if isinstance(jumps, dict):
        jumps = list(jumps.values())
    jumps = [] if jumps is None else [float(x) for x in np.atleast_1d(np.asarray(jumps, dtype=float))]
    switches = pick("switch_times_s", "switch_times")
    out = dict(status=status, rms_ratio=None if rms is None else float(rms), control_jumps_v=jumps,
               switch_times_s=[] if switches is None else [float(x) for x in np.atleast_1d(switches)])
    series = pick("series", "signals", "timeseries") or {}
    ssrc = [series, result]

    def ser(*names):
        for s in ssrc:
            v = lookup(s, *names)
            if v is not None:
                return v
        return None

    t = ser("t", "time", "t_s")
    sigma = ser("sigma", "active", "mode_index")
    th = ser("theta_hat", "theta_est", "estimates")
    tr = ser("theta_true", "theta_plant")
    if tr is None and t is not None and theta_nominal is not None:
        tr = theta_true_from_events(t, lookup(result, "events", default=[]), theta_nominal)
    wrong = None
    if all(v is not None for v in (t, sigma, th, tr)):
        try:
            w = wrong_controller_time(t, sigma, th, tr, weights.convergence_tol)
            out.update(w)
            wrong = w["wrong_fraction"]
        except (ValueError, TypeError):
            wrong = None
    out["wrong_fraction"] = wrong
    return out
