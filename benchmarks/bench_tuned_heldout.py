"""Designs on the tuning job's own held-out scenarios, each run paired against H-inf alone on the same
scenario, and (optionally) the summary of a finished tuning job.

usage (from the repository root):
    python benchmarks/bench_tuned_heldout.py N [--job DIR | --job REPORT.json] DESIGN [DESIGN ...]

e.g. from a clean checkout (the committed report of the full-budget tuning job):
    python benchmarks/bench_tuned_heldout.py 512 --job benchmarks/results/tune_full_budget.json \
        designs/zhang2005_tuned.toml designs/zhang2005_recommended.toml

The scenarios are those a default tuning job of designs/zhang2005_recommended.toml holds out:
``workbench.tune.scenarios.generate`` on its ``[tuning]`` section, job seed 0, split
``validate``, indices 0..N-1 (the default job validates on 512). Transients count: each run's
RMS ratio is taken from ``[tuning] metric_from_s`` (2 s) to the end, jumps fall anywhere, the
disturbances include sines and wide bands (the generator's docstring). Every design runs with
designs/zhang2005.toml's H-inf controller (the one the tuning job computes), in mode "hybrid";
H-inf alone is the recommended design in mode "hinf".

The first two rows are H-inf alone itself and MRAC alone (mode "mrac", the first design's G_m):
with the paper's thresholds (designs/zhang2005_recommended.toml) and the tuned design among the
designs given, the table holds the four loops of the tuning report. H-inf alone's own row is above 1
where it fails: its failed run enters at 20 like any loop's, so that row is the floor every loop
shares (validate-0205: the stroke passes 50 mm at 0.51 s, before any switch).

Columns: geometric mean of rms_ratio / rms_ratio(H-inf alone) with a paired-bootstrap 95 %
interval (2000 resamples), below / above 8 Hz (the tuning report's dominant frequency), the
worst ratio, runs above 1.02 x H-inf alone, failed runs (a failed run enters the means at 20,
the tuning's failure cost; where H-inf alone failed too its ratio is taken as 1, as the
tuning's objective does) and the largest stroke max|x_r|.

Below the table, the first design paired against each of the others on the same scenarios
(geometric mean of its ratio over theirs, paired-bootstrap 95 % interval, how many scenarios are
better / worse by more than 0.5 %).

With ``--job`` the file also gets the job's own report lines (a job directory's
tuning_report.json, or a report file itself, such as the committed
benchmarks/results/tune_full_budget.json: the held-out comparison of its tuned point with the
paper's thresholds, its pick and what IPOPT moved). Writes benchmarks/results/tuned_heldout.md.
"""
import json
import math
import os
import subprocess
import sys
import time

import numpy as np

from workbench import sim
from workbench.artefacts import atomic_write_text, statespace_from_dict
from workbench.design.model import load
from workbench.tune import scenarios as tune_scenarios
from workbench.tune.controller import controller_dict
from workbench.tune.objective import dominant_frequency_hz

FAIL = 20.0
OUT = "benchmarks/results/tuned_heldout.md"


def run(design, scs, K, mode):
    """(rms_ratio or nan, stroke) per scenario; batches grouped by duration and truth plant."""
    out, groups = [None] * len(scs), {}
    for i, sc in enumerate(scs):
        groups.setdefault((sc.duration_s, sc.truth is not None), []).append(i)
    for idx in groups.values():
        for i, r in zip(idx, sim.simulate_batch(design, [scs[i] for i in idx], controller=K, mode=mode,
                                                backend="auto")):
            ok = r.status == "ok" and math.isfinite(r.metrics["rms_ratio"])
            out[i] = (r.metrics["rms_ratio"] if ok else math.nan, r.metrics["stroke_m"])
    return out


def boot(logr, rng, n=2000):
    idx = rng.integers(0, logr.size, size=(n, logr.size))
    m = logr[idx].mean(axis=1)
    return math.exp(logr.mean()), math.exp(np.percentile(m, 2.5)), math.exp(np.percentile(m, 97.5))


def job_lines(job):
    """The report lines of a tuning job: ``job`` its directory or its tuning_report.json."""
    path = job if job.endswith(".json") else os.path.join(job, "tuning_report.json")
    with open(path) as f:
        r = json.load(f)
    t, p = r["tuned"], r["paper"]
    lines = [f"\nThe tuning job of `{path}`:\n",
             f"* verdict: {r['verdict']}",
             f"* optimizer: {r['optimizer']}",
             f"* pick: e1 = {t['e1']:.4g}, e2 = {t['e2']:.4g}, t_p = {t['t_p']:.4g} s, origin {t['origin']}, "
             f"G_m bandwidth {t['reference_model']['bandwidth_hz']:.3g} Hz (paper's {p['reference_model']['bandwidth_hz']:.3g} Hz)",
             f"* held-out mean cost paper {p['mean_cost']:.4f} -> tuned {t['mean_cost']:.4f}; selection pool "
             f"{t['selection_scenarios']} scenarios (pooled mean {p['selection_mean_cost']:.4f} -> {t['selection_mean_cost']:.4f})",
             f"* elapsed {r['elapsed_s']:.0f} s, tasks {r['tasks_total']}"]
    ip = r.get("ipopt") or {}
    if ip.get("moved"):
        lines.append(f"* IPOPT polish ({ip.get('ipopt_status')}, {ip.get('iterations')} iterations): {ip.get('decision')}; moved "
                     + ", ".join(f"{m['name']} {m['before']:.4g} -> {m['after']:.4g}" for m in ip["moved"]
                                 if abs(m["relative_change"]) > 1e-3))
    return lines


def write_report(lines, out, t_cpu, t_wall, load_before):
    """The report's lines, closed by the run's CPU and wall time and the load before and after
    (the 2-core machine is shared), printed and written atomically to ``out``."""
    up = subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()
    lines = list(lines) + [f"\nCPU {time.process_time() - t_cpu:.0f} s, wall {time.perf_counter() - t_wall:.0f} s; "
                           f"load average before {load_before[0]:.1f}, after: `{up}` (2-core machine shared by "
                           "other jobs).\n"]
    text = "\n".join(lines) + "\n"
    print(text)
    atomic_write_text(out, text)


def main():
    args = sys.argv[1:]
    job = None
    if "--job" in args:
        k = args.index("--job")
        job = args[k + 1]
        del args[k:k + 2]
    n, designs = int(args[0]), args[1:]
    t_cpu, t_wall, load_before = time.process_time(), time.perf_counter(), os.getloadavg()
    K = statespace_from_dict(controller_dict(load("designs/zhang2005.toml")))
    rec = load("designs/zhang2005_recommended.toml")
    env = rec.extra.get("environment")
    scs = [sim.Scenario.from_spec(tune_scenarios.generate(rec.tuning, rec.plant, 0, "validate", i), env)
           for i in range(n)]
    fdom = np.array([dominant_frequency_hz(sc.disturbance) for sc in scs])
    below = fdom < 8.0
    h = run(rec, scs, K, "hinf")
    hr = np.array([x[0] for x in h])
    h_ok = np.where(np.isfinite(hr), hr, 1.0)
    cmd = "python benchmarks/bench_tuned_heldout.py " + " ".join(sys.argv[1:])
    lines = [f"# Tuned designs on the tuning job's held-out scenarios\n\nCommand: `{cmd}` (the scenarios and "
             "columns are in the script's docstring).\n",
             f"{n} held-out scenarios of the default job (seed 0), {int(below.sum())} below 8 Hz; H-inf alone "
             f"failed on {int(np.sum(~np.isfinite(hr)))}, its largest stroke {1e3 * max(x[1] for x in h):.2f} mm.\n",
             "| design | overall (paired 95 %) | below 8 Hz | above 8 Hz | worst | > 1.02 x H-inf | failed (H-inf too) "
             "| max stroke mm |", "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    brng = np.random.default_rng(0)
    qs = {}

    def row(label, o):
        r = np.array([x[0] for x in o])
        fail = ~np.isfinite(r)
        q = np.where(fail, FAIL, r / h_ok)
        lq = np.log(q)
        g, gb, ga = boot(lq, brng), boot(lq[below], brng), boot(lq[~below], brng)
        lines.append(f"| {label} | {g[0]:.3f} [{g[1]:.3f}, {g[2]:.3f}] | {gb[0]:.3f} [{gb[1]:.3f}, {gb[2]:.3f}] | "
                     f"{ga[0]:.3f} [{ga[1]:.3f}, {ga[2]:.3f}] | {q.max():.3f} | {int(np.sum(q > 1.02))} | "
                     f"{int(fail.sum())} ({int(np.sum(fail & ~np.isfinite(hr)))}) | "
                     f"{1e3 * np.nanmax([x[1] for x in o]):.2f} |")
        print(lines[-1], flush=True)
        return q

    # the four-loop table's first two rows: H-inf alone (1 by definition; its failures and stroke) and
    # MRAC alone with the first design's G_m
    row("H-inf alone", h)
    row(f"MRAC alone (`{designs[0]}`, mode mrac)", run(load(designs[0]), scs, K, "mrac"))
    for path in designs:
        qs[path] = row(f"`{path}`", run(load(path), scs, K, "hybrid"))
    if len(designs) > 1:
        first = designs[0]
        lines.append(f"\nPaired: `{first}` against each other design, same scenarios:\n")
        for path in designs[1:]:
            lr = np.log(qs[first] / qs[path])
            g = boot(lr, brng)
            lines.append(f"* / `{path}`: {g[0]:.3f} [{g[1]:.3f}, {g[2]:.3f}]; better by > 0.5 % on "
                         f"{int(np.sum(lr < math.log(0.995)))}, worse on {int(np.sum(lr > math.log(1.005)))}")
    if job:
        lines += job_lines(job)
    write_report(lines, OUT, t_cpu, t_wall, load_before)


if __name__ == "__main__":
    main()
