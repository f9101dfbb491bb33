"""Benchmark of IPOPT on the recommended design (workbench.tune.polish) -> benchmarks/results/tune_ipopt.md

    python benchmarks/bench_tune_ipopt.py --job DIR [--run] [--out benchmarks/results/tune_ipopt.md]

1. ``--run``: the default tuning run of ``designs/zhang2005_recommended.toml`` (its own
   ``[tuning]`` budget, the 2-worker LocalCluster), timed: wall time, CPU seconds of the command
   and its workers (``/usr/bin/time -v``: user + system, children reaped), load average before
   and after (the machine is shared). Without ``--run`` the timing the last ``--run`` wrote to
   ``DIR/timing.json`` is read.
2. From ``DIR/tuning_report.json``: what IPOPT moved (each parameter before / after), its status,
   and the derivative-free pick against IPOPT's point on the held-out scenarios, paired.
3. The gradient check (workbench.tune.gradcheck) on the job's first four training scenarios at
   the point IPOPT started from, with the job's controller: the relaxed gradient at k = 1e3
   against central differences of the exact simulator at steps 0.2 and 0.1.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import resource
import shlex
import subprocess
import sys
import time

import numpy as np
from dataclasses import replace
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

DESIGN = ROOT / "designs" / "zhang2005_recommended.toml"


def _moved_rows(moved):
    """The table rows of what IPOPT moved: G_m's log parameters as the factor on the pole /
    damping, the others as a relative change."""
    rows = []
    for m in moved:
        rc = m.get("relative_change")
        if m["name"].startswith("G_m"):
            ch = f"x {math.exp(m['after'] - m['before']):.3f}"
        else:
            ch = f"{100 * rc:+.1f} %" if rc is not None and rc == rc else "—"
        rows.append(f"| {m['name']} | {m['before']:.6g} | {m['after']:.6g} | {ch} |")
    return rows


def timed_run(job: Path) -> dict:
    """The default command through the console script's ``main(argv)`` (the same entry point)."""
    argv = ["tune", str(DESIGN.relative_to(ROOT)), "--out", str(job), "--no-progress"]
    code = f"import sys; from workbench.cli.main import main; sys.exit(main({argv!r}))"
    l0, t0, w0 = os.getloadavg(), time.time(), time.perf_counter()
    p = subprocess.run(["/usr/bin/time", "-v", sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)
    wall, l1 = time.perf_counter() - w0, os.getloadavg()
    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    rec = {"command": "workbench " + " ".join(argv), "returncode": p.returncode, "wall_s": wall,
           "cpu_user_s": ru.ru_utime, "cpu_sys_s": ru.ru_stime, "load_before": list(l0), "load_after": list(l1),
           "started_utc": time.strftime("%Y-%m-%d %H:%M:%S", time.gmtime(t0))}
    job.mkdir(parents=True, exist_ok=True)
    (job / "timing.json").write_text(json.dumps(rec, indent=1))
    (job / "stdout.txt").write_text(p.stdout + "\n---stderr---\n" + p.stderr)
    return rec


def gradient_check(job: Path, report: dict, small: bool = False) -> dict:
    from workbench import sim
    from workbench.design.model import load
    from workbench.design.tuning import tuning_spec
    from workbench.tune import scenarios as tune_scenarios
    from workbench.tune.controller import read_job_controller
    from workbench.tune.gradcheck import exact_gradient_check
    from workbench.tune.objective import CostWeights
    from workbench.tune.polish import POLISH_SCHEDULE, point_names
    from workbench.tune.relaxed import RelaxedModel, exact_costs, thresholds_of

    D = load(DESIGN)
    ts = tuning_spec(D)
    if small:     # the test's case (tests/tune/test_gradcheck.py): one 4-s scenario, a jump at 1-2 s
        ts = replace(ts, duration_s=4.0, jump_time_s=(1.0, 2.0))
    K = read_job_controller(job)
    w = CostWeights.from_spec(ts, D)
    env = D.extra.get("environment")
    scs = [sim.Scenario.from_spec(tune_scenarios.generate(ts, D.plant, report["seed"], "train", i), env)
           for i in range(1 if small else 4)]
    # the start in the polish's order (the stored record's dicts come back with sorted keys)
    st = {m["name"]: m["before"] for m in report["ipopt"]["moved"]}
    st.update({t: getattr(D.supervisor, t) for t in thresholds_of(D) if t not in st})
    thr = thresholds_of(D)
    gm = [m["before"] for m in report["ipopt"]["moved"] if m["name"].startswith("G_m ")]
    q = (st["e1"], st["e2"], st["t_p"])
    ref = exact_costs(D, scs, K, q, w, mode="hinf")
    c0 = time.process_time()
    m = RelaxedModel(D, scs, K, w, q_ref=q + tuple(gm), tune_G_m=bool(gm), thresholds=thr,
                     thr_ref=[st[t] for t in thr], reference=ref, window="gauss")
    x = list(q) + gm + [st[t] for t in thr]
    res = exact_gradient_check(m, x, k=POLISH_SCHEDULE[-1], names=point_names(m))
    res["k1000"] = exact_gradient_check(m, x, k=1.0e3, names=point_names(m), differences=res["differences"])
    me = RelaxedModel(D, scs, K, w, q_ref=q + tuple(gm), tune_G_m=bool(gm), thresholds=thr,
                      thr_ref=[st[t] for t in thr], reference=ref, exact=True)
    res_exact = exact_gradient_check(me, x, names=point_names(me), differences=res["differences"])
    res["frozen_trace"] = res_exact
    res["cpu_s"] = time.process_time() - c0
    res["case"] = ("one 4-s training scenario (seed stream of the job, a jump at 1-2 s)" if small
                   else f"the job's first four training scenarios ({ts.duration_s:g} s)")
    return res


def builds_benchmark(n: int = 32, chunk: int = 8) -> list:
    """One candidate on the first ``n`` training scenarios (H-inf alone, then the hybrid) in tasks
    of ``chunk``, in a fresh cache folder: chunks in index order (the job before) and grouped by
    truth plant (``workbench.tune.job.truth_key``, the job now), each with its own candidate (its
    own libraries). Returns the report lines (CPU with the compiler's child processes)."""
    import tempfile

    from workbench.artefacts import statespace_to_dict
    from workbench.design.model import design_hash, load
    from workbench.design.tuning import tuning_spec
    from workbench.sim.hinf_ctrl import builtin_controller
    from workbench.tune import scenarios as tune_scenarios
    from workbench.tune.evaluate import code_hash, evaluate_task
    from workbench.tune.job import truth_key

    D = load(DESIGN)
    ts = tuning_spec(D)
    K = builtin_controller(D)

    def cpu():
        a, b = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
        return a.ru_utime + a.ru_stime + b.ru_utime + b.ru_stime

    base = dict(design_path=str(DESIGN), design_hash=design_hash(D), job_seed=0, code_hash=code_hash(),
                controller=statespace_to_dict(K))
    keys = [truth_key(tune_scenarios.generate(ts, D.plant, 0, "train", i)) for i in range(n)]
    groups = {}
    for i, k in enumerate(keys):
        groups.setdefault(k, []).append(i)
    orders = {"index order": [list(range(a, min(a + chunk, n))) for a in range(0, n, chunk)],
              "grouped by truth plant": [g[a:a + chunk] for _, g in sorted(groups.items())
                                         for a in range(0, len(g), chunk)]}
    old = os.environ.get("WORKBENCH_CACHE_DIR")
    out = [f"Library builds: one candidate on the first {n} training scenarios ({sum(k != () for k in keys)} with "
           f"a truth plant), H-inf alone then the hybrid, tasks of {chunk}, fresh cache folder (load "
           f"{' '.join(f'{v:.1f}' for v in os.getloadavg())}):", "",
           "| chunking | tasks | libraries built | CPU [s] (with the compiler) |", "|---|---|---|---|"]
    built = 0
    try:
        with tempfile.TemporaryDirectory() as tmp:
            os.environ["WORKBENCH_CACHE_DIR"] = tmp
            for j, (name, chunks) in enumerate(orders.items()):
                cand = dict(e1=2.0e-5 * (1 + 1e-3 * (j + 1)), e2=3.5e-5, t_p=0.5)     # its own libraries
                c0 = cpu()
                for mode in ("hinf", "hybrid"):
                    for idx in chunks:
                        p = dict(base, candidate=cand, split="train", indices=idx)
                        if mode == "hinf":
                            p["mode"] = "hinf"
                        evaluate_task(p)
                nb = len(list((Path(tmp) / "sim").glob("loop_*.so")))
                out.append(f"| {name} | {2 * len(chunks)} | {nb - built} | {cpu() - c0:.1f} |")
                built = nb
    finally:
        if old is None:
            os.environ.pop("WORKBENCH_CACHE_DIR", None)
        else:
            os.environ["WORKBENCH_CACHE_DIR"] = old
    return out


def polish_study(job: Path, report: dict, n_held_out: int, proximal: float) -> dict:
    """The polish as it is now, run on a finished job's selection: from the job's derivative-free
    pick, on the pool's scenarios :func:`~workbench.tune.job_polish.informative_indices` picks
    (POLISH_SCENARIOS, POLISH_ITERATIONS), then the job's step rule (the fractions STEP_FRACTIONS of
    IPOPT's move simulated on the whole selection pool, the lowest pooled mean taken, kept under the
    job's acceptance rule) and the chosen point against the pick on the first ``n_held_out``
    held-out scenarios, paired. Every exact row (the pick's included) is simulated here with the
    current code: the job's stored rows are the simulator of the job's commit, whose design may have
    had other options (pairing them with new rows would compare two simulators); only H-inf alone's
    rows (no supervisor) are read from the job's store."""
    import sqlite3

    from workbench import sim
    from workbench.design.model import load
    from workbench.design.tuning import tuning_spec
    from workbench.tune import scenarios as tune_scenarios
    from workbench.tune.candidates import Candidate
    from workbench.tune.controller import read_job_controller
    from workbench.tune.job_polish import POLISH_ITERATIONS, POLISH_SCENARIOS, informative_indices
    from workbench.tune.objective import CostWeights
    from workbench.tune.polish import STEP_FRACTIONS, polish, step_candidates
    from workbench.tune.relaxed import exact_costs
    from workbench.tune.report import isolation_ratios
    from workbench.tune.statistics import paired_bootstrap, paired_ratio_bootstrap

    t0, c0 = time.perf_counter(), time.process_time()
    D, ts = load(DESIGN), tuning_spec(load(DESIGN))
    K = read_job_controller(job)
    w = CostWeights.from_spec(ts, D)
    env = D.extra.get("environment")
    con = sqlite3.connect(f"file:{job / 'results.sqlite'}?mode=ro", uri=True)

    def rows(prefix, n):
        out = []
        for i in range(n):
            r = con.execute("SELECT payload FROM results WHERE task_id = ?", (f"{prefix}/s{i:04d}",)).fetchone()
            out.append(json.loads(r[0]))
        return out

    ip = report["ipopt"]
    before = {m["name"]: m["before"] for m in ip["moved"]}
    # the options the design has now beyond the job's (their thresholds at the design's values)
    thr = [n for n in before if not n.startswith("G_m") and n not in ("e1", "e2", "t_p")]
    start = Candidate(before["e1"], before["e2"], before["t_p"], ip.get("start_origin", "refine"),
                      tuple(before[n] for n in before if n.startswith("G_m ")), tuple((n, before[n]) for n in thr))
    seed, cap = int(report["seed"]), float(ts.failure_cost)
    n_pool = int(ip["pool_scenarios"])
    ref_train = rows("ref/train/hinf", n_pool)

    def scen(split, i):
        return sim.Scenario.from_spec(tune_scenarios.generate(ts, D.plant, seed, split, i), env)

    def exact(cand, split, n, ref):
        point = (cand.e1, cand.e2, cand.t_p) + tuple(cand.gm or ())
        return exact_costs(D, [scen(split, i) for i in range(n)], K, point, w, thresholds=dict(cand.sup or ()),
                           reference=ref, backend="auto")

    pool_start = exact(start, "train", n_pool, ref_train)
    idx = informative_indices([r["cost"] for r in pool_start], POLISH_SCENARIOS, cap)
    run, cand = polish(D, ts, K, [scen("train", i) for i in idx], [ref_train[i] for i in idx], start,
                       proximal=proximal, max_iter=POLISH_ITERATIONS)
    out = {"proximal": float(proximal), "indices": idx, "n_scenarios": len(idx), "iterations_max": POLISH_ITERATIONS,
           "run": run.as_dict(), "proposal": None if cand is None else cand.as_dict()}
    if cand is not None:
        steps = [cand] + step_candidates(run.start, run.result, STEP_FRACTIONS[1:])
        c_s = [r["cost"] for r in pool_start]
        tried = []
        for c in steps:
            rw = exact(c, "train", n_pool, ref_train)
            tried.append({"fraction": 1.0 if c is cand else float(c.origin.split("*")[1]), "cand": c.as_dict(),
                          "pool_mean": float(np.mean([r["cost"] for r in rw])),
                          "pool_paired": paired_bootstrap(c_s, [r["cost"] for r in rw], seed)})
        best = min(range(len(tried)), key=lambda i: tried[i]["pool_mean"])
        chosen, pp = steps[best], tried[best]["pool_paired"]
        mean0, mean1 = float(np.mean(c_s)), tried[best]["pool_mean"]
        out["steps"] = [{k: v for k, v in t.items() if k != "cand"} for t in tried]
        out["pool"] = {"n": n_pool, "mean_start": mean0, "mean_ipopt": mean1, "paired": pp,
                       "fraction": tried[best]["fraction"],
                       "accepted": bool(mean1 < mean0 and pp["improvement_ci95"][0] > 0)}
        n = int(n_held_out)
        ho_ref = rows("ref/validate/hinf", n)
        ho_start = exact(start, "validate", n, ho_ref)
        ho_new = exact(chosen, "validate", n, ho_ref)
        out["held_out"] = {
            "n": n, "fraction": tried[best]["fraction"], "mean_cost_start": float(np.mean([r["cost"] for r in ho_start])),
            "mean_cost_ipopt": float(np.mean([r["cost"] for r in ho_new])),
            "cost_paired": paired_bootstrap([r["cost"] for r in ho_start], [r["cost"] for r in ho_new], seed),
            "isolation_ipopt_over_start": paired_ratio_bootstrap(isolation_ratios(ho_new, ho_ref, cap),
                                                                 isolation_ratios(ho_start, ho_ref, cap), seed)}
    out["wall_s"], out["cpu_s"] = time.perf_counter() - t0, time.process_time() - c0
    return out


def study_held_out(job: Path, report: dict, st: dict, n_held_out: int) -> dict:
    """A finished study's chosen point (its fraction of IPOPT's move, rebuilt from the study's
    start and result) against the derivative-free pick on the first ``n_held_out`` held-out
    scenarios, both simulated with the current code (``held_out`` of :func:`polish_study`)."""
    import sqlite3

    from workbench import sim
    from workbench.design.model import load
    from workbench.design.tuning import tuning_spec
    from workbench.tune import scenarios as tune_scenarios
    from workbench.tune.candidates import Candidate, candidate_from_dict
    from workbench.tune.controller import read_job_controller
    from workbench.tune.objective import CostWeights
    from workbench.tune.polish import step_candidates
    from workbench.tune.relaxed import exact_costs
    from workbench.tune.report import isolation_ratios
    from workbench.tune.statistics import paired_bootstrap, paired_ratio_bootstrap

    D, ts = load(DESIGN), tuning_spec(load(DESIGN))
    K, w, env = read_job_controller(job), CostWeights.from_spec(ts, D), D.extra.get("environment")
    con = sqlite3.connect(f"file:{job / 'results.sqlite'}?mode=ro", uri=True)
    seed, cap, n = int(report["seed"]), float(ts.failure_cost), int(n_held_out)
    ref = [json.loads(con.execute("SELECT payload FROM results WHERE task_id = ?",
                                  (f"ref/validate/hinf/s{i:04d}",)).fetchone()[0]) for i in range(n)]
    r = st["run"]
    frac = st["pool"]["fraction"]
    x0 = r["start"]
    names = list(x0)
    start = Candidate(x0["e1"], x0["e2"], x0["t_p"], "start", tuple(x0[k] for k in names if k.startswith("G_m")),
                      tuple((k, x0[k]) for k in names if k not in ("e1", "e2", "t_p") and not k.startswith("G_m")))
    chosen = candidate_from_dict(st["proposal"]) if frac == 1.0 else step_candidates(r["start"], r["result"], (frac,))[0]
    scs = [sim.Scenario.from_spec(tune_scenarios.generate(ts, D.plant, seed, "validate", i), env) for i in range(n)]

    def exact(c):
        return exact_costs(D, scs, K, (c.e1, c.e2, c.t_p) + tuple(c.gm or ()), w, thresholds=dict(c.sup or ()),
                           reference=ref, backend="auto")

    a, b = exact(start), exact(chosen)
    return {"n": n, "fraction": frac, "mean_cost_start": float(np.mean([x["cost"] for x in a])),
            "mean_cost_ipopt": float(np.mean([x["cost"] for x in b])),
            "cost_paired": paired_bootstrap([x["cost"] for x in a], [x["cost"] for x in b], seed),
            "isolation_ipopt_over_start": paired_ratio_bootstrap(isolation_ratios(b, ref, cap),
                                                                 isolation_ratios(a, ref, cap), seed)}


def _study_lines(st: dict) -> list:
    r = st["run"]
    n_sc = st.get("n_scenarios", len(st["indices"]))
    picks = ("at the pool's cost quantiles (workbench.tune.job_polish.informative_indices)" if "n_scenarios" in st
             else "the largest gains and losses against H∞ alone")
    L = ["", f"## The polish as it is now, on this job's selection (study, regularization {st.get('proximal', 0.05):g})", "",
         f"`--polish-study`: from the same derivative-free pick, on the selection pool's scenarios {st['indices']} "
         f"({picks}), at most {st.get('iterations_max', 8)} IPOPT iterations, with the regularization toward the start "
         f"({st.get('proximal', 0.05):g} ‖z − z₀‖²/2), the objective scaled to a unit start gradient and IPOPT's "
         f"mu_init 1e-4. Status {r['status']}, IPOPT `{r['ipopt_status']}`, {r['iterations']} iterations; relaxed cost "
         f"{_f(r['relaxed_start'])} -> {_f(r['relaxed_end'])}; exact on its {n_sc} training scenarios "
         f"{_f(r['exact_start'])} -> {_f(r['exact_end'])}; {r['reason'] or ''} Polish wall / CPU {r['wall_s']:.0f} / "
         f"{r['cpu_s']:.0f} s; the study's {st['wall_s']:.0f} / {st['cpu_s']:.0f} s"
         + (" (every exact row simulated by the study with this branch's simulator)." if "steps" in st else "."), "",
         "| parameter | before | after | change |", "|---|---|---|---|"]
    L += _moved_rows(r["moved"])
    if st.get("steps"):
        L += ["", "The fractions of IPOPT's move on the whole selection pool (exact, paired with the pick):", "",
              "| fraction | pooled mean cost | improvement, 95 % interval | better / worse |", "|---|---|---|---|"]
        for t in st["steps"]:
            pp = t["pool_paired"]
            L.append(f"| {t['fraction']:g} | {t['pool_mean']:.4f} | [{100 * pp['improvement_ci95'][0]:.2f}, "
                     f"{100 * pp['improvement_ci95'][1]:.2f}] % | {pp['tuned_better']} / {pp['tuned_worse']} |")
    if st.get("pool"):
        p, pp = st["pool"], st["pool"]["paired"]
        frac = f" (fraction {p['fraction']:g})" if "fraction" in p else ""
        L += ["", f"* selection pool ({p['n']} scenarios, exact): mean cost {p['mean_start']:.4f} -> {p['mean_ipopt']:.4f}{frac}; "
                  f"improvement 95 % interval [{100 * pp['improvement_ci95'][0]:.2f}, {100 * pp['improvement_ci95'][1]:.2f}] % "
                  f"(IPOPT better on {pp['tuned_better']}, worse on {pp['tuned_worse']}); the job's rule "
                  f"{'keeps' if p['accepted'] else 'does not keep'} it"]
    if st.get("steps") and st.get("held_out"):
        jr = st.get("_job_ipopt") or {}
        L += ["", "Why the first version did not transfer and this one does in part: the relaxed cost was the exact "
              "one on its training scenarios (the job's IPOPT lowered both), so neither the relaxation's bias nor "
              "the iteration limit lost the gain; its four training scenarios (the job's first four; in the earlier "
              "studies the pool's extremes, its largest gain and loss against H∞ alone) were too few and, as "
              "extremes, atypical: IPOPT fitted them (their exact cost fell 5-15 %) and the pool and the held-out "
              "set got worse. Six scenarios at the pool's cost quantiles and the pool's choice of the step fraction "
              "turn the direction into a small gain on both (below); t_p stays held (the exact cost has no "
              "derivative in it at the step grid: tests/tune/test_relaxed_t_p.py), and the thresholds the relaxed "
              "gradient sees flat (relock_move, guard_converged, guard_data_s) do not move."]
    if st.get("held_out"):
        h, iso, cp = st["held_out"], st["held_out"]["isolation_ipopt_over_start"], st["held_out"]["cost_paired"]
        L += [f"* held-out (the first {h['n']} of the job's scenarios, exact): mean cost {h['mean_cost_start']:.4f} -> "
              f"{h['mean_cost_ipopt']:.4f}, improvement 95 % interval [{100 * cp['improvement_ci95'][0]:.2f}, "
              f"{100 * cp['improvement_ci95'][1]:.2f}] % (IPOPT better on {cp['tuned_better']}, worse on "
              f"{cp['tuned_worse']}); isolation IPOPT / derivative-free (geometric mean of the "
              f"paired ratios) {iso['geometric_mean_ratio']:.4f} [{iso['ratio_ci95'][0]:.4f}, {iso['ratio_ci95'][1]:.4f}]"]
    return L


def _f(x, d=4):
    return "—" if x is None else (f"{x:.{d}g}" if isinstance(x, float) else str(x))


def write(out: Path, timing: dict, report: dict, gc: dict | None, argv=None) -> None:
    ip = report.get("ipopt") or {}
    cpu = timing["cpu_user_s"] + timing["cpu_sys_s"]
    L = [f"# IPOPT on the recommended design (`workbench.tune.polish`)", "",
         f"Command: `python benchmarks/bench_tune_ipopt.py {shlex.join(argv or [])}` (this file is written by it); "
         f"the timed run: `{timing['command']}` ({'by this command' if '--run' in (argv or []) else 'timed before: DIR/timing.json, wall and CPU of the command and its workers through the same entry point as --run'}).",
         f"Machine: {platform.platform()}, {os.cpu_count()} CPUs, Python {platform.python_version()}; run "
         f"{timing['started_utc']} UTC." + (f" {report['_note']}" if report.get("_note") else ""), "",
         "## The default tuning run", "",
         "| | |", "|---|---|",
         f"| wall time | {timing['wall_s']:.0f} s ({timing['wall_s'] / 60:.1f} min) |",
         f"| CPU time (command and its workers, user + system) | {cpu:.0f} s; / 2 cores = {cpu / 120:.1f} min |",
         f"| load average before / after (2 cores, shared) | {' '.join(f'{v:.1f}' for v in timing['load_before'])}"
         f" / {' '.join(f'{v:.1f}' for v in timing['load_after'])} |",
         f"| tasks (scenario simulations of {report['objective']['duration_s']:g} s) | {report['tasks_total']} |",
         f"| IPOPT polish: wall / CPU (its process) | {_f(ip.get('wall_s'), 3)} s / {_f(ip.get('cpu_s'), 3)} s |",
         f"| optimizer line of the report | {report['optimizer']} |", ""]
    par = report.get("cpu_parent_s")
    rerun = report.get("_polish_rerun")
    if rerun is not None:
        # the job ran to the end with a polish that failed at once (first), then only the polish
        # and its exact evaluations were run again on the same store (rerun): the whole job is the
        # first run without its failed polish plus the rerun
        first_par, failed = rerun["first_parent_s"], rerun["failed_polish_s"]
        rcpu = rerun["timing"]["cpu_user_s"] + rerun["timing"]["cpu_sys_s"]
        L += [f"The polish rerun (the same command on the same store, its failed polish record deleted): "
              f"wall {rerun['timing']['wall_s']:.0f} s, CPU {rcpu:.0f} s, load "
              f"{' '.join(f'{v:.1f}' for v in rerun['timing']['load_before'])} before.", ""]
        work = cpu - first_par
        par = first_par - failed + par
        cpu = work + par
    if par is not None:
        work = cpu - par
        L += ["## Where the time goes, and the wall time of an idle 2-core machine", "",
              f"* CPU of the job's own process (serial: synthesis, robustness checks, the IPOPT polish, "
              f"report and plots; the dask scheduler beside the workers): {par:.0f} s; the workers' "
              f"(the simulations, two in parallel): {work:.0f} s (total {cpu:.0f} s, load "
              f"{' '.join(f'{v:.1f}' for v in timing['load_before'])} before).",
              f"* wall estimate on an idle 2-core machine: {par:.0f} + {work:.0f} / 2 = {par + work / 2:.0f} s "
              f"({(par + work / 2) / 60:.1f} min; target <= 15 min). It assumes the serial part does not "
              f"overlap the workers (an upper bound on it) and the two workers stay busy (the task lists "
              f"are interleaved across candidates so that they start on different ones)."]
        st = next((x for x in report.get("_study") or () if x.get("steps")), None)
        if st is not None and ip.get("cpu_s"):
            # the polish as it is now in this job: the job's serial CPU with its polish replaced by
            # the study's, and the workers' with the extra pool runs of the step fractions (at the
            # job's mean CPU per task)
            extra = (len(st["steps"]) - 1) * st["pool"]["n"] * work / report["tasks_total"]
            par2, work2 = par - ip["cpu_s"] + st["run"]["cpu_s"], work + extra
            L += [f"* with the polish as it is now (the study below: its CPU {st['run']['cpu_s']:.0f} s in place of "
                  f"the job's {ip['cpu_s']:.0f} s, and {len(st['steps']) - 1} more points on the {st['pool']['n']}-scenario "
                  f"pool, {extra:.0f} s of worker CPU at the job's mean per task): {par2:.0f} + {work2:.0f} / 2 = "
                  f"{par2 + work2 / 2:.0f} s ({(par2 + work2 / 2) / 60:.1f} min; target <= 15 min). The polish's relaxed "
                  f"model evaluates its scenarios on threads (casadi map), so on an idle machine it shares the two "
                  f"cores and this serial estimate is an upper bound."]
        if report.get("_builds"):
            L += [""] + report["_builds"]
        L.append("")
    if ip:
        L += ["## What IPOPT moved", "",
              f"Start: the derivative-free pick ({ip.get('start_origin')}); status {ip['status']}, IPOPT "
              f"`{ip['ipopt_status']}`, {ip['iterations']} iterations; relaxed cost {_f(ip['relaxed_start'])} -> "
              f"{_f(ip['relaxed_end'])}; exact cost on its {len(ip['scenarios'])} training scenarios "
              f"{_f(ip['exact_start'])} -> {_f(ip['exact_end'])}. Decision: {ip.get('decision')}.", "",
              "| parameter | before | after | change |", "|---|---|---|---|"]
        L += _moved_rows(ip["moved"])
        if ip.get("scenario_indices") is not None:
            L += ["", f"Training scenarios of the relaxed model: indices {ip['scenario_indices']} of the selection "
                      f"pool (the largest gains and losses of the start against H∞ alone; "
                      f"`workbench.tune.job_polish.informative_indices`)."]
        if ip.get("pool_scenarios"):
            pp = ip.get("pool_paired")
            L += ["", f"Selection pool ({ip['pool_scenarios']} training scenarios, exact): mean cost "
                      f"{ip['pool_mean_start']:.4f} (derivative-free) -> {ip['pool_mean_ipopt']:.4f} (IPOPT); runs at "
                      f"the cost cap {ip['pool_n_at_cap_start']} -> {ip['pool_n_at_cap_ipopt']}"
                      + (f"; improvement 95 % interval [{100 * pp['improvement_ci95'][0]:.2f}, "
                         f"{100 * pp['improvement_ci95'][1]:.2f}] % (paired bootstrap; IPOPT better on "
                         f"{pp['tuned_better']}, worse on {pp['tuned_worse']})" if pp else "")
                      + f"; selected: {ip['selected']}."]
        ho = ip.get("held_out")
        if ho:
            cp, iso = ho["cost_paired"], ho["isolation_ipopt_over_derivative_free"]
            L += ["", f"## Held-out ({ho['n']} scenarios, exact simulator): IPOPT's point vs the derivative-free pick",
                  "", "| | derivative-free | IPOPT |", "|---|---|---|",
                  f"| mean paired cost | {ho['mean_cost_derivative_free']:.4f} | {ho['mean_cost_ipopt']:.4f} |",
                  f"| isolation vs H∞ alone (geometric mean) | {ho['isolation_vs_hinf_derivative_free']:.4f} | "
                  f"{ho['isolation_vs_hinf_ipopt']:.4f} |",
                  f"| runs at the cost cap | {ho['n_at_cap_derivative_free']} | {ho['n_at_cap_ipopt']} |", "",
                  f"* mean cost, IPOPT over derivative-free: improvement {100 * (1 - ho['mean_cost_ipopt'] / ho['mean_cost_derivative_free']):.2f} %, "
                  f"95 % interval [{100 * cp['improvement_ci95'][0]:.2f}, {100 * cp['improvement_ci95'][1]:.2f}] % "
                  f"(paired bootstrap; IPOPT better on {cp['tuned_better']}, worse on {cp['tuned_worse']})",
                  f"* isolation, IPOPT / derivative-free (geometric mean of the paired ratios): "
                  f"{iso['geometric_mean_ratio']:.4f} [{iso['ratio_ci95'][0]:.4f}, {iso['ratio_ci95'][1]:.4f}]"]
    bf = report.get("_before")
    if bf:
        bip = bf.get("ipopt") or {}
        L += ["", "## The same default run before (the polish as it was)", "",
              f"Job `{bf['_job']}` (timing: wall {bf['_timing']['wall_s']:.0f} s, CPU "
              f"{bf['_timing']['cpu_user_s'] + bf['_timing']['cpu_sys_s']:.0f} s, load "
              f"{' '.join(f'{v:.1f}' for v in bf['_timing']['load_before'])} before): the polish on the first four "
              f"training scenarios, IPOPT's default barrier, no regularization, kept on a lower pooled mean. "
              f"IPOPT `{bip.get('ipopt_status')}`, {bip.get('iterations')} iterations; relaxed "
              f"{_f(bip.get('relaxed_start'))} -> {_f(bip.get('relaxed_end'))}; exact on its training scenarios "
              f"{_f(bip.get('exact_start'))} -> {_f(bip.get('exact_end'))}. Decision: {bip.get('decision')}.", ""]
        bho = bip.get("held_out")
        if bho:
            iso = bho["isolation_ipopt_over_derivative_free"]
            L.append(f"* held-out isolation, IPOPT / derivative-free (geometric mean of the paired ratios): "
                     f"{iso['geometric_mean_ratio']:.4f} [{iso['ratio_ci95'][0]:.4f}, {iso['ratio_ci95'][1]:.4f}]; "
                     f"mean cost {bho['mean_cost_derivative_free']:.4f} -> {bho['mean_cost_ipopt']:.4f}")
        moved = [m for m in bip.get("moved", []) if m["after"] != m["before"]]
        L.append(f"* parameters moved: {', '.join(m['name'] for m in moved) or 'none'}")
        L.append(f"* optimizer line: {bf.get('optimizer')}")
    for st in report.get("_study") or ():
        L += _study_lines(st)
    if gc:
        L += ["", "## Gradient check against the exact simulator", "",
              f"Case: {gc['case']}, at IPOPT's start point, the job's controller. Relaxed "
              f"gradient at k = {gc['k']:g} (the polish's sharpness; Gaussian window pulse; k = 1e3 beside it) against central "
              f"differences of the EXACT mean paired cost at steps {gc['steps'][0]:g} and {gc['steps'][1]:g} in z "
              f"(log units; t_p snapped to the step grid). A variable is *smooth* where the two differences agree "
              f"within {100 * gc['smooth_rtol']:.0f} %, *flat* where the exact cost did not change, else *staircase*; "
              f"the relaxed gradient *agrees* with a smooth one when its sign is the same and the ratio to the "
              f"smaller step's difference is within a factor {gc['agree_factor']:g}. Relaxed cost "
              f"{gc['J_relaxed']:.4f}, exact {gc['J_exact']:.4f}. The frozen-trace column is the same loop traced "
              f"with EXACT operations (decisions and RST schedule frozen): casadi's derivative of what does not "
              f"switch. CPU {gc['cpu_s']:.0f} s.", "",
              f"| variable | exact D(0.2) | exact D(0.1) | class | relaxed k = {gc['k']:g} | agrees | relaxed k = 1e3 "
              "| agrees | frozen trace | agrees |",
              "|---|---|---|---|---|---|---|---|---|---|"]
        k1 = gc.get("k1000", {}).get("rows") or [{"relaxed": math.nan, "agrees": None}] * len(gc["rows"])
        for r, a, e in zip(gc["rows"], k1, gc["frozen_trace"]["rows"]):
            L.append(f"| {r['name']} | {r['exact_step']:.4g} | {r['exact_half']:.4g} | {r['class']} | "
                     f"{r['relaxed']:.4g} | {r['agrees']} | {a['relaxed']:.4g} | {a['agrees']} | "
                     f"{e['relaxed']:.4g} | {e['agrees']} |")
        sm = [r for r in gc["rows"] if r["class"] == "smooth"]
        sg = sum(r["relaxed"] * r["exact_half"] > 0 for r in sm)
        L += ["", f"Counts: {gc['n']} variables; smooth {gc['n_smooth']}, flat {gc['n_flat']}, staircase "
                  f"{gc['n_staircase']}. Relaxed: agrees on {gc['n_agree']} of {gc['n_smooth'] + gc['n_flat']} "
                  f"smooth or flat ({_f(gc['agree_fraction'], 3)}); same sign on {sg} of {len(sm)} smooth. Frozen "
                  f"trace: agrees on {gc['frozen_trace']['n_agree']} of "
                  f"{gc['frozen_trace']['n_smooth'] + gc['frozen_trace']['n_flat']}."]
    out.write_text("\n".join(L) + "\n", encoding="utf-8")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--job", required=True, type=Path)
    ap.add_argument("--run", action="store_true")
    ap.add_argument("--no-gradcheck", action="store_true")
    ap.add_argument("--no-builds", action="store_true", help="skip the library-build comparison")
    ap.add_argument("--builds-from", type=Path, help="reuse the library-build lines (a JSON list) of an earlier call")
    ap.add_argument("--polish-rerun", type=Path, help="timing.json of a rerun of only the polish (DIR/timing.json "
                    "is then the first run's, DIR/tuning_report_first.json its report)")
    ap.add_argument("--small", action="store_true", help="gradient check on one 4-s scenario (the test's case)")
    ap.add_argument("--gradcheck-from", type=Path, help="reuse a gradcheck.json this script wrote")
    ap.add_argument("--before", type=Path, help="a job directory of the same run with the earlier polish "
                    "(its report and timing.json), set beside this one")
    ap.add_argument("--polish-study", type=int, metavar="N_HELD_OUT", help="run the polish as it is now on the "
                    "job's selection and its proposal on the pool and the first N_HELD_OUT held-out scenarios "
                    "(DIR/polish_study.json)")
    ap.add_argument("--proximal", type=float, default=0.05, help="the study's regularization weight")
    ap.add_argument("--job-note", help="a sentence on the job's code, printed under the machine line")
    ap.add_argument("--study-from", type=Path, nargs="+", help="reuse polish_study*.json files this script wrote")
    ap.add_argument("--study-held-out", type=int, metavar="N", help="with --study-from: the studies' chosen points "
                    "against the pick on the first N held-out scenarios again (written back into the files)")
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "tune_ipopt.md")
    a = ap.parse_args(argv)
    timing = timed_run(a.job) if a.run else json.loads((a.job / "timing.json").read_text())
    report = json.loads((a.job / "tuning_report.json").read_text())
    report["_job"] = str(a.job)
    report["_note"] = a.job_note
    if a.polish_rerun is not None:
        first = json.loads((a.job / "tuning_report_first.json").read_text())
        report["_polish_rerun"] = {"timing": json.loads(a.polish_rerun.read_text()),
                                   "first_parent_s": first["cpu_parent_s"], "failed_polish_s": first["ipopt"]["cpu_s"]}
    if a.before is not None:
        report["_before"] = dict(json.loads((a.before / "tuning_report.json").read_text()), _job=str(a.before),
                                 _timing=json.loads((a.before / "timing.json").read_text()))
    if a.study_from is not None:
        report["_study"] = [json.loads(f.read_text()) for f in a.study_from]
        if a.study_held_out is not None:
            for f, st in zip(a.study_from, report["_study"]):
                st["held_out"] = study_held_out(a.job, report, st, a.study_held_out)
                f.write_text(json.dumps(st, indent=1, default=float))
    elif a.polish_study is not None:
        st = polish_study(a.job, report, a.polish_study, a.proximal)
        report["_study"] = [st]
        (a.job / f"polish_study_w{a.proximal:g}.json").write_text(json.dumps(st, indent=1, default=float))
    if a.builds_from is not None:
        report["_builds"] = json.loads(a.builds_from.read_text())
    elif not a.no_builds:
        report["_builds"] = builds_benchmark()
    if a.gradcheck_from is not None:
        gc = json.loads(a.gradcheck_from.read_text())
    else:
        gc = None if a.no_gradcheck or not report.get("ipopt") else gradient_check(a.job, report, a.small)
    if gc is not None and a.gradcheck_from is None:
        (a.job / "gradcheck.json").write_text(json.dumps(gc, indent=1, default=float))
    write(a.out, timing, report, gc, sys.argv[1:] if argv is None else argv)
    print(a.out.read_text())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
