"""Benchmark of the tuning pipeline: scenario evaluations per second and one full run.

    python benchmarks/bench_tune.py [--quick] [--out benchmarks/results/tune.md] [--no-full]

Measures
--------
1. exact-simulator evaluations per second (one task = one candidate on one
   scenario, ``workbench.tune.evaluate.evaluate_task``), in process and
   through a 2-worker ``LocalCluster`` (cluster start-up included and
   reported separately);
2. the wall time of one full tuning job at the default sizes (``[tuning]``
   defaults: 32 training, 64 held-out scenarios, 24 + 1 candidates);
3. the overhead of the batch machinery alone with the stand-in task
   function (no simulation; tasks that take 0 s and 50 s ms), so the cost
   of dask + the SQLite store is known independently of the simulator.

When ``workbench.sim`` is not importable (or the H∞ synthesis fails) items
1 and 2 are reported as not measured, with the reason.
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

DESIGN = ROOT / "designs" / "zhang2005.toml"


def _tasks(base, cands, n, split="train", chunk=None):
    out = []
    for ci, c in enumerate(cands):
        if chunk is None:
            for i in range(n):
                out.append((f"{split}/c{ci:03d}/s{i:04d}", dict(base, candidate=c.as_dict(), split=split, index=i)))
        else:
            for a in range(0, n, chunk):
                idx = list(range(a, min(a + chunk, n)))
                out.append((tuple(f"{split}/c{ci:03d}/s{i:04d}" for i in idx),
                            dict(base, candidate=c.as_dict(), split=split, indices=idx)))
    return out


def _n(tasks):
    return sum(len(t) if isinstance(t, tuple) else 1 for t, _ in tasks)


def _rate(tasks, fn, scheduler, tmp, label):
    from workbench.tune.batch import run_tasks
    from workbench.tune.store import ResultStore

    with ResultStore(Path(tmp) / label, {"bench": label}) as s:
        r = run_tasks(tasks, fn, s, scheduler=scheduler, n_workers=2, progress=False)
    n = _n(tasks)
    return {"label": label, "tasks": n, "wall_s": r.elapsed_s, "per_s": n / r.elapsed_s,
            "startup_s": r.startup_s,
            "per_s_after_startup": n / max(r.elapsed_s - r.startup_s, 1e-9),
            "task_mean_s": r.compute_s / max(r.computed, 1)}


def overhead(tmp):
    from workbench.design import design_hash
    from workbench.tune.evaluate import synthetic_task
    from workbench.tune.job import make_candidates
    from workbench.tune.spec import load

    d, t = load(DESIGN)
    base = {"design_path": str(DESIGN), "design_hash": design_hash(d), "job_seed": 0, "controller": None}
    cands = make_candidates(d, t, 0)[:10]
    rows = []
    for sleep in (0.0, 0.05):
        b = dict(base, sleep_s=sleep)
        tasks = _tasks(b, cands, 20)
        for sched in ("inprocess", "local"):
            rows.append(dict(_rate(tasks, synthetic_task, sched, tmp, f"stand-in sleep={sleep} {sched}"),
                             scheduler=sched, sleep_s=sleep))
    return rows


def exact(tmp, n_tasks):
    from workbench.design import design_hash
    from workbench.tune.evaluate import evaluate_task
    from workbench.tune.job import _controller_dict, make_candidates
    from workbench.tune.spec import load

    try:
        import workbench.sim  # noqa: F401
    except ImportError as exc:
        return {"error": f"workbench.sim not importable: {exc}"}
    d, t = load(DESIGN)
    t0 = time.perf_counter()
    try:
        K = _controller_dict(d)
    except Exception as exc:  # noqa: BLE001
        return {"error": f"H-infinity controller unavailable: {exc}"}
    t_K = time.perf_counter() - t0
    base = {"design_path": str(DESIGN), "design_hash": design_hash(d), "job_seed": 0, "controller": K}
    cands = make_candidates(d, t, 0)[:2]
    out = {"controller_s": t_K, "rows": [], "duration_s": t.duration_s, "step_s": t.step_s}
    for sched, chunk in (("inprocess", None), ("local", None), ("inprocess", 4)):
        tasks = _tasks(base, cands, max(n_tasks // 2, 1), chunk=chunk)
        out["rows"].append(dict(_rate(tasks, evaluate_task, sched, tmp, f"exact {sched} chunk={chunk}"),
                                scheduler=sched + ("" if chunk is None else f", {chunk} side by side")))
    n_full = (t.candidates + 1 + len(t.starts)) * t.train + 2 * t.validate
    best = max(r["per_s_after_startup"] for r in out["rows"])
    out["full_tasks"] = n_full
    out["full_estimate_min"] = n_full / best / 60.0
    return out


def full(tmp, out_dir=None):
    from workbench.tune.job import run_job

    t0 = time.perf_counter()
    try:
        rep = run_job(DESIGN, Path(out_dir) if out_dir else Path(tmp) / "full", progress=True)
    except Exception as exc:  # noqa: BLE001
        return {"error": f"{type(exc).__name__}: {exc}"}
    return {"wall_s": time.perf_counter() - t0, "report": {k: rep[k] for k in (
        "paper", "tuned", "improvement", "verdict", "tasks_total", "tasks_computed_this_run", "train",
        "validate")}}


def markdown(res) -> str:
    L = ["# Tuning benchmark (`benchmarks/bench_tune.py`)", "",
         f"Machine: {res['machine']}; run {res['date']}; load average at start {res['load']}.", ""]
    ex = res.get("exact")
    L += ["## Exact-simulator evaluations per second", ""]
    if ex is None:
        L += ["Not run (`--no-exact`).", ""]
    elif "error" in ex:
        L += [f"**Not measured**: {ex['error']}.", ""]
    else:
        L += [f"H∞ controller (computed once in the parent): {ex['controller_s']:.1f} s.", "",
              "| where | tasks | wall [s] | cluster start [s] | evaluations/s (wall) | evaluations/s (after start) | mean task [s] |",
              "|---|---|---|---|---|---|---|"]
        for r in ex["rows"]:
            L.append(f"| {r['scheduler']} | {r['tasks']} | {r['wall_s']:.1f} | {r['startup_s']:.1f} | {r['per_s']:.3f} | "
                     f"{r['per_s_after_startup']:.3f} | {r['task_mean_s']:.3f} |")
        L += ["", f"Scenario: {ex['duration_s']} s at step {ex['step_s']} s. A full default job is "
              f"{ex['full_tasks']} evaluations: at the best rate above that is about "
              f"{ex['full_estimate_min']:.0f} min.", ""]
    fu = res.get("full")
    L += ["## One full tuning run at the default sizes", ""]
    if fu is None:
        why = "the exact simulator is not available (above)" if (ex or {}).get("error") else "`--no-full`"
        L += [f"Not run: {why}.", ""]
    elif "error" in fu:
        L += [f"**Not measured**: {fu['error']}.", ""]
    else:
        r = fu["report"]
        L += [f"Wall time {fu['wall_s']:.0f} s ({fu['wall_s'] / 60:.1f} min; target < 15 min), "
              f"{r['tasks_total']} tasks, train {r['train']}, held-out {r['validate']}.", "",
              f"* paper: mean {r['paper']['mean_cost']:.4g}, worst {r['paper']['worst_cost']:.4g}",
              f"* tuned: mean {r['tuned']['mean_cost']:.4g}, worst {r['tuned']['worst_cost']:.4g} "
              f"(e1 {r['tuned']['e1']:.3g}, e2 {r['tuned']['e2']:.3g}, t_p {r['tuned']['t_p']:.3g})",
              f"* improvement {100 * r['improvement']:.1f} %: {r['verdict']}", ""]
    L += ["## Batch machinery alone (stand-in task function, no simulation)", "",
          "200 tasks (10 candidates × 20 scenarios); LocalCluster wall time includes its start-up.", "",
          "| task sleep [s] | where | wall [s] | cluster start [s] | tasks/s (wall) | tasks/s (after start) |",
          "|---|---|---|---|---|---|"]
    for r in res["overhead"]:
        L.append(f"| {r['sleep_s']} | {r['scheduler']} | {r['wall_s']:.2f} | {r['startup_s']:.2f} | {r['per_s']:.1f} | "
                 f"{r['per_s_after_startup']:.1f} |")
    L += ["", "Raw numbers: see the JSON block below.", "", "```json", json.dumps(res, indent=1, default=str), "```", ""]
    return "\n".join(L)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "tune.md"))
    ap.add_argument("--tasks", type=int, default=16, help="exact evaluations per scheduler")
    ap.add_argument("--no-full", action="store_true")
    ap.add_argument("--no-exact", action="store_true")
    ap.add_argument("--full-out", default=None, help="keep the full job's directory here (must be new)")
    ap.add_argument("--full-max-min", type=float, default=30.0,
                    help="skip the full run when its estimate exceeds this many minutes")
    a = ap.parse_args(argv)
    import os

    res = {"machine": f"{platform.platform()}, {os.cpu_count()} CPUs, Python {platform.python_version()}",
           "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
           "load": " ".join(f"{x:.1f}" for x in os.getloadavg())}
    with tempfile.TemporaryDirectory() as tmp:
        res["overhead"] = overhead(tmp)
        res["exact"] = None if a.no_exact else exact(tmp, a.tasks)
        ex = res["exact"] or {}
        if a.no_full or ex.get("error"):
            res["full"] = None
        elif ex.get("full_estimate_min", 0) > a.full_max_min:
            res["full"] = {"error": f"skipped: estimated {ex['full_estimate_min']:.0f} min at the measured rate "
                                    f"(> --full-max-min {a.full_max_min:g}; target < 15 min)"}
        else:
            res["full"] = full(tmp, a.full_out)
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    Path(a.out).write_text(markdown(res))
    print(markdown(res))
    return 0


if __name__ == "__main__":
    sys.exit(main())
