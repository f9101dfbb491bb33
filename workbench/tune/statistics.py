"""Statistics of a candidate's cost rows: summaries, failure counts, the paired
bootstrap of the held-out improvement and the worst-case criterion.

A row is one scenario's cost breakdown (:func:`workbench.tune.objective.cost`).
The cost is heavy-tailed: a run that fails or reaches the cost cap
(``[tuning].failure_cost``) weighs as much as dozens of ordinary runs, so the
counts of such runs are reported beside every mean.
"""

from __future__ import annotations

import numpy as np

__all__ = ["summary", "components", "paired_bootstrap", "worst_case_no_worse", "geometric_mean",
           "paired_ratio_bootstrap", "BOOTSTRAP_SPAWN_KEY",
           "BOOTSTRAP_RESAMPLES"]

BOOTSTRAP_SPAWN_KEY = 7       # the bootstrap's seed stream: SeedSequence(job seed, spawn_key=(7,))
BOOTSTRAP_RESAMPLES = 2000


def summary(costs: list, cap: float | None = None) -> dict:
    """Mean, worst, median, 90th and 95th percentile of ``costs`` and their
    number ``n``; with ``cap``, ``n_at_cap``: the runs that failed or were capped
    at ``cap`` (the cost of a failed run is the cap)."""
    c = np.asarray(costs, dtype=float)
    out = {"mean_cost": float(np.mean(c)), "worst_cost": float(np.max(c)), "n": int(c.size),
           "median_cost": float(np.median(c)), "p90_cost": float(np.quantile(c, 0.9)),
           "p95_cost": float(np.quantile(c, 0.95))}
    if cap is not None:
        out["n_at_cap"] = int(np.sum(c >= cap * (1 - 1e-12)))
    return out


def components(rows: list, cap: float | None = None) -> dict:
    """Failure counts and the uncapped worst case of a candidate's rows.

    ``failed``: simulator failures (diverged beyond the stroke limit,
    non-finite); ``n_capped``: live runs whose cost reached ``cap`` (vibration
    amplified ~cap-fold: an unstable or limit-cycling episode, not a near
    miss); ``worst_cost_uncapped``: the largest cost of the live runs without
    the cap (None if every run failed); the mean of each cost term, the
    switch counts and the largest control jump at a switch."""
    out = {}
    for k in ("rms_ratio", "bump", "wrong_fraction"):
        v = [r.get(k) for r in rows if r.get(k) is not None]
        out[f"mean_{k}"] = float(np.mean(v)) if v else None
    out["failed"] = int(sum(bool(r.get("failed")) for r in rows))
    live = [r for r in rows if not r.get("failed")]
    unc = [r.get("cost_uncapped", r["cost"]) for r in live]
    unc = [float(u) for u in unc if u is not None]
    out["worst_cost_uncapped"] = float(max(unc)) if unc else None
    if cap is not None:
        out["n_capped"] = int(sum(u >= cap * (1 - 1e-12) for u in unc))
    sw = [int(r.get("n_switches", 0)) for r in rows]
    out["mean_switches"] = float(np.mean(sw)) if sw else 0.0
    out["max_switches"] = int(max(sw)) if sw else 0
    out["max_control_jump_v"] = float(max((r.get("max_control_jump_v") or 0.0) for r in rows)) if rows else 0.0
    out["wrong_time_available"] = bool(rows) and all(r.get("wrong_time_available") for r in rows)
    return out


def paired_bootstrap(paper_costs, tuned_costs, seed: int, n_resamples: int = BOOTSTRAP_RESAMPLES) -> dict:
    """How sure the held-out improvement is: a paired bootstrap over the scenarios.

    Both cost arrays are over the same scenarios (index ``i`` is the same
    scenario for both); each resample draws scenario indices with replacement
    and computes ``1 - mean(tuned) / mean(paper)``.

    Returns
    -------
    dict
        ``improvement_ci95`` (2.5 and 97.5 % quantiles), ``tuned_better`` and
        ``tuned_worse`` (scenario counts), ``method``.
    """
    cp = np.asarray(paper_costs, dtype=float)
    ct = np.asarray(tuned_costs, dtype=float)
    n = cp.size
    rs = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(BOOTSTRAP_SPAWN_KEY,)))
    idx = rs.integers(0, n, size=(n_resamples, n))
    boot = 1.0 - ct[idx].mean(axis=1) / np.maximum(cp[idx].mean(axis=1), 1e-300)
    return {"improvement_ci95": [float(np.quantile(boot, 0.025)), float(np.quantile(boot, 0.975))],
            "tuned_better": int(np.sum(ct < cp - 1e-12)), "tuned_worse": int(np.sum(ct > cp + 1e-12)),
            "method": f"paired bootstrap over the held-out scenarios, {n_resamples} resamples"}


def worst_case_no_worse(paper: dict, tuned: dict) -> tuple:
    """The worst-case criterion on the held-out set: ``(ok, reason)``.

    The capped ``worst_cost`` alone says nothing once both sets have a run at
    the cap. So "no worse" means all three of: no more simulator failures
    (``failed``), no more runs at the cost cap (``n_at_cap``, failures
    included), and a largest uncapped live-run cost (``worst_cost_uncapped``)
    no larger than the paper's."""
    parts = []
    ok = True
    for k, lab in (("failed", "failed runs"), ("n_at_cap", "runs at the cost cap")):
        good = tuned[k] <= paper[k]
        ok &= good
        parts.append(f"{lab} {paper[k]} -> {tuned[k]}{'' if good else ' (MORE)'}")
    wp, wt = paper.get("worst_cost_uncapped"), tuned.get("worst_cost_uncapped")
    good = wt is not None and (wp is None or wt <= wp * (1 + 1e-12))
    ok &= good
    parts.append(f"worst uncapped live-run cost {wp if wp is None else f'{wp:.4g}'} -> "
                 f"{wt if wt is None else f'{wt:.4g}'}{'' if good else ' (WORSE)'}")
    return bool(ok), "; ".join(parts)


def geometric_mean(x) -> float | None:
    """exp(mean(log x)) of positive values (None for none)."""
    v = np.asarray([float(a) for a in x], dtype=float)
    return float(np.exp(np.mean(np.log(v)))) if v.size else None


def paired_ratio_bootstrap(ratios_a, ratios_b, seed: int, n_resamples: int = BOOTSTRAP_RESAMPLES) -> dict:
    """95 % interval of the geometric mean of ``a_i / b_i`` over paired scenarios.

    ``ratios_a``, ``ratios_b``: per-scenario isolation of two loops relative to the
    same reference (index ``i`` is the same scenario). Each resample draws scenario
    indices with replacement; the statistic is ``exp(mean(log a_i - log b_i))``
    (< 1: a isolates better than b). ``improvement_ci95`` is ``1 - `` that interval.
    """
    la = np.log(np.asarray(ratios_a, dtype=float))
    lb = np.log(np.asarray(ratios_b, dtype=float))
    d = la - lb
    n = d.size
    if n == 0:
        return {"geometric_mean_ratio": None, "ratio_ci95": None, "improvement_ci95": None, "a_better": 0,
                "a_worse": 0, "n": 0, "method": "no paired scenarios"}
    rs = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(BOOTSTRAP_SPAWN_KEY, 1)))
    idx = rs.integers(0, n, size=(n_resamples, n))
    boot = np.exp(d[idx].mean(axis=1))
    lo, hi = float(np.quantile(boot, 0.025)), float(np.quantile(boot, 0.975))
    return {"geometric_mean_ratio": float(np.exp(d.mean())), "ratio_ci95": [lo, hi],
            "improvement_ci95": [1.0 - hi, 1.0 - lo], "a_better": int(np.sum(d < -1e-12)),
            "a_worse": int(np.sum(d > 1e-12)), "n": int(n),
            "method": f"paired bootstrap of the geometric mean ratio over the held-out scenarios, "
                      f"{n_resamples} resamples"}
