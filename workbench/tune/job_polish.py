"""Step 4c of a tuning job (:func:`workbench.tune.job.run_job`): the IPOPT polish of the
derivative-free pick (:func:`workbench.tune.polish.polish`), its exact evaluation on the
selection pool and its entry in the report (the held-out comparison with the derivative-free
pick, paired).

The functions take the job's own records (its ``_Job`` and ``_Selection``: the store, the
task runner, the pooled rows) as plain objects.
"""

from __future__ import annotations

import math

import numpy as np

from workbench import sim
from workbench.tune import scenarios as tune_scenarios
from workbench.tune.candidates import candidate_from_dict, filter_admissible
from workbench.tune.evaluate import controller_from_payload
from workbench.tune.polish import STEP_FRACTIONS, polish, step_candidates
from workbench.tune.report import isolation_ratios
from workbench.tune.statistics import paired_bootstrap, paired_ratio_bootstrap

__all__ = ["polish_wanted", "polish_step", "polish_report", "informative_indices", "POLISH_ID", "POLISH_SCENARIOS",
           "POLISH_ITERATIONS", "POLISH_VERSION"]

POLISH_ID = "optimizer/polish"         # the IPOPT polish's record and proposal (resume)
# the polish's definition: a stored record of another one is run again on resume
POLISH_VERSION = 2
# training scenarios of the polish's relaxed model and IPOPT's iterations (the build and each
# iteration cost in proportion to the scenarios: 6 x 15 s at 5 iterations is about the CPU of the
# 4 at 8 of the first version, ~4 min of the default run's ~11 on an idle 2-core machine). Four
# scenarios picked at the pool's extremes overfitted: on the default job's, the exact cost of the
# four fell 15 % while the pool's rose 0.7 % and the held-out set's 0.9 %
POLISH_SCENARIOS = 6
POLISH_ITERATIONS = 5


def informative_indices(costs, n: int, cap: float) -> list:
    """``n`` scenarios of the start's selection pool that carry its supervisor's decisions and
    stand for the pool: among the live runs whose cost is not 1 (the hybrid never left H-inf
    there: no gradient) and below the cost cap (a diverged run has none either), ranked by cost,
    the ones at the ranks ``(j + 1/2) m / n`` (``m`` of them; the pool's quantiles, extremes
    excluded); the pool's first scenarios make up the rest. The largest gains and losses the
    polish trained on before are the pool's least typical runs: IPOPT's step fitted them and
    lost on the rest (module constants)."""
    live = sorted((c, i) for i, c in enumerate(costs) if math.isfinite(c) and c < cap * (1 - 1e-12)
                  and abs(c - 1.0) > 1e-9)
    m = len(live)
    picks = [live[int((j + 0.5) * m / n)][1] for j in range(n)] if m >= n else [i for _, i in live]
    picks = list(dict.fromkeys(picks))
    picks += [i for i in range(len(costs)) if i not in picks][:n - len(picks)]
    return sorted(picks)


def polish_wanted(design) -> bool:
    """The polish runs where the batch optimiser does not: designs with the supervisor options
    (the paper's scheme keeps the multi-start IPOPT of step 3)."""
    sup = design.supervisor
    return bool(sup.immediate_fallback or sup.performance_monitor)


def polish_step(job, cands: list, sel, robust, log) -> dict:
    """Step 4c: IPOPT from the derivative-free pick (:func:`workbench.tune.polish.polish`) on
    the relaxed model of the selection pool's most informative scenarios
    (:func:`informative_indices`); its point on the same selection pool as the compass search's
    neighbours, kept when its pooled mean is lower, the paired 95 % interval of the improvement
    above 0, and no more runs at the cost cap than the paper's. Returns the record (the report's
    ``ipopt`` entry)."""
    design, tspec = job.design, job.tspec
    start_i = sel.best_i
    start = cands[start_i]
    rec = job.store.get(POLISH_ID)
    if rec is None or rec.get("start_key") != start.key or rec.get("polish_version") != POLISH_VERSION:
        n_pool = len(sel.pooled[start_i])
        n = max(1, min(POLISH_SCENARIOS, n_pool))
        idx = informative_indices([x["cost"] for x in sel.pooled[start_i]], n, tspec.failure_cost)
        env = design.extra.get("environment")
        scs = [sim.Scenario.from_spec(tune_scenarios.generate(tspec, design.plant, job.base["job_seed"], "train", i),
                                      env) for i in idx]
        refs = job.reference("train", n_pool)
        run, cand = polish(design, tspec, controller_from_payload(job.base["controller"]), scs,
                           [refs[i] for i in idx], start, log=log, max_iter=POLISH_ITERATIONS)
        rec = dict(run.as_dict(), start_key=start.key, start_origin=start.origin, scenario_indices=idx,
                   polish_version=POLISH_VERSION,
                   proposal=dict(cand.as_dict(), origin=cand.origin) if cand is not None else None)
        job.store.put(POLISH_ID, rec)
    rec = dict(rec, accepted=False, candidate_index=None)
    if rec["proposal"] is None:
        rec["decision"] = f"nothing to evaluate ({rec['status']}: {rec['reason'] or rec['ipopt_status']})"
        return rec
    first = candidate_from_dict(rec["proposal"])
    steps = [first] + step_candidates(rec.get("start") or {}, rec.get("result") or {}, STEP_FRACTIONS[1:])
    kept, _, _ = filter_admissible(design, tspec, steps, log, checker=robust, keep_first=False)
    if not kept:
        rec["decision"] = "the proposal fails the robustness check of its G_m"
        return rec
    n_pool = len(sel.pooled[start_i])
    job.reference("train", n_pool)
    cap = tspec.failure_cost * (1 - 1e-12)
    start_costs = [x["cost"] for x in sel.pooled[start_i]]
    tried = []
    for cand in kept:
        r = job.run(job.tasks(cand, f"polish/{cand.key}", "train", n_pool), n_pool, f"ipopt polish ({cand.origin})")
        rows = [r.results[f"polish/{cand.key}/s{i:04d}"] for i in range(n_pool)]
        tried.append((float(np.mean([x["cost"] for x in rows])), cand, rows))
    # the fraction of IPOPT's move the pool prefers (STEP_FRACTIONS), then the acceptance rule on it
    mean, cand, rows = min(tried, key=lambda t: t[0])
    ncap = int(sum(x["cost"] >= cap for x in rows))
    cands.append(cand)
    ci = len(cands) - 1
    train = [x["cost"] for x in rows[:job.n_train]]
    sel.train_mean = np.append(sel.train_mean, np.mean(train))
    sel.train_worst = np.append(sel.train_worst, np.max(train))
    sel.train_ncap = np.append(sel.train_ncap, sum(x >= cap for x in train))
    sel.pooled[ci], sel.sel_mean[ci], sel.sel_ncap[ci] = rows, mean, ncap
    sel.finalists.append(ci)
    # kept only when the pool says so beyond its noise: a lower pooled mean, no more runs at the cap
    # than the paper's, and the paired bootstrap's 95 % interval of the improvement above 0 (IPOPT's
    # moves are small, and a lower mean alone was as likely the pool's noise as a gain)
    pool_paired = paired_bootstrap(start_costs, [x["cost"] for x in rows], int(job.base["job_seed"]))
    accepted = bool(ncap <= sel.sel_ncap[0] and mean < sel.sel_mean[start_i]
                    and pool_paired["improvement_ci95"][0] > 0.0)
    if accepted:
        sel.best_i = ci
        sel.final_check = robust.check(cand.gm) if cand.gm is not None else None
    rec.update(accepted=bool(accepted), candidate_index=ci, pool_scenarios=n_pool,
               pool_mean_start=float(sel.sel_mean[start_i]), pool_mean_ipopt=mean,
               pool_n_at_cap_start=int(sel.sel_ncap[start_i]), pool_n_at_cap_ipopt=ncap, pool_paired=pool_paired,
               step_fraction=_fraction(cand.origin),
               steps=[{"fraction": _fraction(c.origin), "key": c.key, "pool_mean": m,
                       "pool_n_at_cap": int(sum(x["cost"] >= cap for x in rw)),
                       "pool_paired": paired_bootstrap(start_costs, [x["cost"] for x in rw], int(job.base["job_seed"]))}
                      for m, c, rw in tried],
               decision=("kept: lower pooled mean, paired 95 % interval of the improvement above 0" if accepted else
                         "not kept: its pooled mean is not lower beyond the paired 95 % interval (or more runs at "
                         "the cost cap than the paper's)"))
    log(f"ipopt polish: pooled mean cost {rec['pool_mean_start']:.4f} (derivative-free) -> {mean:.4f} (IPOPT); "
        f"{'kept' if accepted else 'not kept'}")
    return rec


def _fraction(origin: str) -> float:
    """The step fraction of a polish candidate's origin (``relaxed-ipopt`` is the whole move)."""
    return float(origin.split("*", 1)[1]) if "*" in origin else 1.0


def polish_report(job, cands, rec, dfo_i, best_i, val, n_val, seed) -> dict | None:
    """The report's ``ipopt`` entry: the polish record and, when it proposed a point, both points
    on the held-out scenarios, paired (mean cost and the isolation's geometric mean)."""
    if rec is None:
        return None
    out = {k: v for k, v in rec.items() if k != "rounds"}
    out["rounds"] = rec.get("rounds")
    ci = rec.get("candidate_index")
    out["selected"] = "ipopt" if best_i == ci and ci is not None else "derivative-free"
    if ci is None:
        return out
    a, b = val[cands[dfo_i].key], val[cands[ci].key]
    hinf = [job.refs[("hinf", "validate", i)] for i in range(n_val)]
    cap = job.tspec.failure_cost
    out["held_out"] = {
        "n": n_val,
        "mean_cost_derivative_free": float(np.mean([x["cost"] for x in a])),
        "mean_cost_ipopt": float(np.mean([x["cost"] for x in b])),
        "cost_paired": paired_bootstrap([x["cost"] for x in a], [x["cost"] for x in b], seed),
        "isolation_vs_hinf_derivative_free": float(np.exp(np.mean(np.log(isolation_ratios(a, hinf, cap))))),
        "isolation_vs_hinf_ipopt": float(np.exp(np.mean(np.log(isolation_ratios(b, hinf, cap))))),
        "isolation_ipopt_over_derivative_free": paired_ratio_bootstrap(isolation_ratios(b, hinf, cap),
                                                                       isolation_ratios(a, hinf, cap), seed),
        "n_at_cap_derivative_free": int(sum(x["cost"] >= cap * (1 - 1e-12) for x in a)),
        "n_at_cap_ipopt": int(sum(x["cost"] >= cap * (1 - 1e-12) for x in b)),
    }
    return out
