"""The guard's cases: where H-inf alone amplifies (RMS ratio > 1.2 from 2 s), does the hybrid isolate (< 1)?
And what does the best engagement possible allow at all (an oracle)?

usage (from the repository root):
    python benchmarks/bench_guard_cases.py

Cases (the 20 Hz guard cases of benchmarks/bench_hybrid_independent.py): a 0.78 ms Pade(3) delay as
truth plant, a 20 Hz sine of 1 m/s^2, a jump at 3 s to (a1, a2, b) x nominal of DELAY_JUMPS (15 s),
and ind-027 of the independent set (N = 102, seed 2026: a 143 Hz valve truth plant, a 0.5-30 Hz band,
jumps at 1.82 s and 8.38 s; 20 s). The RMS ratio from 2 s to the end (transients count), and from 6 s.

Loops (designs/zhang2005.toml's controller K in every one):
  hinf          H-inf alone
  before guard  benchmarks/cases/zhang2005_tuned_before_guard_zeros.toml: the tuned design (G_m zeros -1.2,
                -130 rad/s) as shipped before guard_zeros and guard_relock
  before graded the same with [supervisor] guard_graded (the guard's settle time graded by H-inf's measured
                degradation)
  tuned         designs/zhang2005_tuned.toml: with [supervisor] guard_zeros = [-1.6, -100] (an engagement out of
                a degraded H-inf tracks G_m with the paper's zeros) and guard_relock
  tuned graded  the same with guard_graded (not shipped)
  paper zeros   benchmarks/cases/zhang2005_tuned_observer.toml: tuned with the paper's G_m zeros -1.6, -100
                for every engagement (its 20 Hz ideal MRAC ratio 0.83 against 0.95), the rest as shipped

The oracle. For each delay case and each of the two G_m: MRAC alone (mode "mrac") on the post-jump plant
from t = 0 with the estimate started at the truth (the RST solved on the true post-jump plant), its
ratio over 3-15 s (steady state). The oracle's ratio from 2 s with an engagement at 3 + d s puts
H-inf alone's payload acceleration up to 3 + d and that MRAC's after it (the same z'': the
disturbance and noise streams do not depend on the loop), with no switching transient at all:

    oracle(d)^2 = (sum_{2 <= t < 3 + d} x''_Hinf^2 + sum_{t >= 3 + d} x''_MRAC^2) / sum_{t >= 2} z''^2.

It bounds from below what any engagement at 3 + d can give with that G_m (the hybrid adds the switch's
transient and an estimate that has to converge first). Writes benchmarks/results/guard_cases.md.
"""
import math
import os
import time
from dataclasses import replace

import numpy as np

from workbench import sim
from workbench.artefacts import statespace_from_dict
from workbench.design.model import load
from workbench.design.scenarios import DisturbanceSpec, JumpSpec, TruthComponent, TruthSpec
from workbench.tune.controller import controller_dict

# the report's closing lines and the independent set's draw (this script runs from benchmarks/, on sys.path[0];
# bench_hybrid_independent reads N and SEED from the command line at import, and this script takes none)
from bench_hybrid_independent import draw  # noqa: E402
from bench_tuned_heldout import write_report  # noqa: E402

DELAY_JUMPS = ((0.6, 0.6, 1.4), (1.0, 0.6, 1.4), (1.4, 0.6, 1.4), (1.0, 0.6, 1.0), (1.4, 0.6, 1.0))
DELAYS = (0.0, 0.05, 0.1, 0.17, 0.25, 0.5)
OUT = "benchmarks/results/guard_cases.md"


def independent_case(design, index=27, n_seed=2026):
    """Scenario ``ind-{index}`` of benchmarks/bench_hybrid_independent.py (its draw, the same stream)."""
    rng = np.random.default_rng(n_seed)
    env, nominal = design.extra.get("environment"), np.array(design.plant.theta)
    return [draw(rng, nominal, env, i) for i in range(index + 1)][index][0]


def delay_cases(design):
    env, nominal = design.extra.get("environment"), np.array(design.plant.theta)
    tr = TruthSpec(components=(TruthComponent(kind="delay", delay_s=0.78e-3, pade_order=3),), name="delay")
    return [sim.Scenario(duration_s=15.0, step_s=5e-4, environment=env, truth=tr, metric_window_s=(2.0, 15.0),
                         disturbance=DisturbanceSpec(kind="sine", frequency_hz=(20.0,), amplitude_m_s2=(1.0,)),
                         jumps=(JumpSpec(3.0, *(float(x) for x in nominal * np.array(f))),), name=f"delay {f}")
            for f in DELAY_JUMPS]


def late_ratio(r, t0=6.0):
    m = r.t >= t0
    return float(np.sqrt(np.mean(r.xdd[m] ** 2) / np.mean(r.zdd[m] ** 2)))


def cell(r):
    if not r.ok:
        return "diverged"
    sw = r.metrics["switch_times_s"]
    first = f", MRAC at {sw[0]:.3f} s" if sw else ""
    return f"{r.metrics['rms_ratio']:.3f} / {late_ratio(r):.3f}{first}"


def oracle(design, K, scs, hinf_runs):
    """Per delay case: (MRAC's steady ratio on the post-jump plant, [oracle(d) for d in DELAYS])."""
    nominal = np.array(design.plant.theta)
    post = [replace(sc, jumps=(JumpSpec(0.0, *(float(x) for x in nominal * np.array(f))),),
                    theta0=tuple(float(x) for x in nominal * np.array(f))) for sc, f in zip(scs, DELAY_JUMPS)]
    mr = sim.simulate_batch(design, post, controller=K, mode="mrac", backend="auto")
    out = []
    for h, m in zip(hinf_runs, mr):
        if not np.allclose(h.zdd, m.zdd, rtol=0, atol=0):
            raise RuntimeError("the oracle needs the same z'' in both runs")
        t, w = h.t, h.t >= 2.0
        ez = float(np.sum(h.zdd[w] ** 2))
        steady = float(np.sqrt(np.sum(m.xdd[t >= 3.0] ** 2) / np.sum(m.zdd[t >= 3.0] ** 2)))
        vals = []
        for d in DELAYS:
            after = t >= 3.0 + d
            vals.append(math.sqrt((np.sum(h.xdd[w & ~after] ** 2) + np.sum(m.xdd[after] ** 2)) / ez))
        out.append((steady, vals))
    return out


def main():
    t_cpu, t_wall, load_before = time.process_time(), time.perf_counter(), os.getloadavg()
    K = statespace_from_dict(controller_dict(load("designs/zhang2005.toml")))
    tuned = load("designs/zhang2005_tuned.toml")
    paper_zeros = load("benchmarks/cases/zhang2005_tuned_observer.toml")
    before = load("benchmarks/cases/zhang2005_tuned_before_guard_zeros.toml")

    def graded(d):
        return replace(d, supervisor=replace(d.supervisor, guard_graded=True))

    loops = {"hinf": (tuned, "hinf"), "before guard": (before, "hybrid"), "before graded": (graded(before), "hybrid"),
             "tuned": (tuned, "hybrid"), "tuned graded": (graded(tuned), "hybrid"),
             "paper zeros": (paper_zeros, "hybrid")}
    scs = delay_cases(tuned)
    ind = independent_case(tuned)
    res = {}
    for name, (d, mode) in loops.items():
        res[name] = (sim.simulate_batch(d, scs, controller=K, mode=mode, backend="auto")
                     + sim.simulate_batch(d, [ind], controller=K, mode=mode, backend="auto"))
        print(name, flush=True)
    names = [f"{sc.name} x nominal" for sc in scs] + [f"{ind.name} (valve truth, 2 jumps, 0.5-30 Hz)"]
    lines = ["# The guard's cases: where H-inf alone amplifies, does the hybrid isolate?\n",
             "Command: `python benchmarks/bench_guard_cases.py` (the cases, the loops and the oracle are in the "
             "script's docstring).\n",
             "RMS ratio from 2 s / from 6 s, and the first H-inf -> MRAC switch:\n",
             "| case | " + " | ".join(loops) + " |", "| --- |" + " --- |" * len(loops)]
    for i, n in enumerate(names):
        lines.append(f"| {n} | " + " | ".join(cell(res[k][i]) for k in loops) + " |")
    for k in loops:
        if k != "hinf":
            n_iso = sum(r.ok and r.metrics["rms_ratio"] < 1.0 for r in res[k])
            lines.append(f"* {k}: isolates (< 1 from 2 s) in {n_iso} of {len(names)}")
    lines += ["\nThe oracle (docstring): MRAC alone on the post-jump plant with the RST solved on the truth, its "
              "steady ratio over 3-15 s, and the ratio from 2 s with H-inf alone up to 3 + d s and that MRAC "
              "after it (no switching transient):\n",
              "| jump to (a1, a2, b) x nominal | G_m | MRAC steady | " + " | ".join(f"d = {d:g} s" for d in DELAYS) + " |",
              "| --- | --- | --- |" + " --- |" * len(DELAYS)]
    h_runs = res["hinf"][:len(scs)]
    for label, d in (("tuned (-1.2, -130)", before), ("paper zeros (-1.6, -100)", paper_zeros)):
        for f, (steady, vals) in zip(DELAY_JUMPS, oracle(d, K, scs, h_runs)):
            lines.append(f"| {f} | {label} | {steady:.3f} | " + " | ".join(f"{v:.3f}" for v in vals) + " |")
    write_report(lines, OUT, t_cpu, t_wall, load_before)


if __name__ == "__main__":
    main()
