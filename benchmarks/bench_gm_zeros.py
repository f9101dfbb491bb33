"""The zeros of the tuned design's reference model G_m (Eq. 9), chosen on the tuning's training scenarios.

usage (from the repository root):
    python benchmarks/bench_gm_zeros.py [N_TRAIN]

Why the zeros. Under MRAC with exact estimates the payload acceleration is
``x'' = z'' + s^2 G_m x_ref`` with ``x_ref = G_ref BP z''`` (Sec. 4, Eq. 2), so the MRAC's
isolation is ``|1 + s^2 G_m(jw) G_ref(jw) BP(jw)|``. The G_m family the tuning searches
(workbench/design/reference_model.py) keeps the paper's zeros -1.6 and -100 rad/s fixed; with the
pole at -1 rad/s, the zero at -1.6 makes |G_m| ~ 0.63 from 0.3 to 20 Hz (a lag-lead, DC gain 1), and
``1 + s^2 G_m H`` cannot vanish anywhere in that band. The poles set the RST's closed loop
``A_m A_o`` and its ``R`` (``A R + B S = A_m A_o``); the zeros enter only ``T = B_m / b``, the
feed-forward half (workbench/sim/rst.py). Moving the zeros changes what the MRAC asks of the
plant, not the stability or robustness of its loop: ``R`` and ``S`` stay as they are.

What this script does. Every candidate keeps the tuned G_m's poles and its DC gain of 1 and takes
the zeros ``-z1, -z2`` of a grid. Each is run in the hybrid loop (designs/zhang2005_tuned.toml's
supervisor, designs/zhang2005.toml's H-inf controller) on N_TRAIN (default 160) scenarios of the
default tuning job's TRAINING split (``workbench.tune.scenarios.generate``, job seed 0, split
"train": disjoint from the "validate" split of benchmarks/bench_tuned_heldout.py and from the
independent set of benchmarks/bench_hybrid_independent.py), each paired against H-inf alone on the
same scenario, the ratio from 2 s to the end (transients count). Rule: the lowest geometric mean
among the candidates with no more runs above 1.02 x H-inf alone than the zeros before and no
larger stroke than H-inf alone's. The table also gives the ideal MRAC ratio ``|1 + s^2 G_m H|`` at a
few frequencies (exact estimates, no noise). Writes benchmarks/results/gm_zeros.md.
"""
import math
import os
import sys
import time
from dataclasses import replace

import numpy as np

from workbench import sim
from workbench.artefacts import statespace_from_dict
from workbench.design.model import load
from workbench.design.reference_model import ReferenceModelFamily
from workbench.lti.realize import TFSpec
from workbench.sim.reference import reference_tf
from workbench.tune import scenarios as tune_scenarios
from workbench.tune.controller import controller_dict
from workbench.tune.objective import dominant_frequency_hz

# the held-out benchmark's batch runner (this script runs from benchmarks/, on sys.path[0])
from bench_tuned_heldout import run, write_report

N = int(sys.argv[1]) if len(sys.argv) > 1 else 160
FAIL = 20.0
Z1 = (1.1, 1.2, 1.3, 1.6)
Z2 = (100.0, 130.0, 180.0)   # 70 rad/s was worse than 100 at z1 = 1.1 and 1.2 in a first pass (0.936, 0.912)
BEFORE = (1.6, 100.0)
F_CHECK = (1.0, 2.0, 3.0, 5.0, 8.0, 10.0, 20.0)
OUT = "benchmarks/results/gm_zeros.md"


def with_zeros(design, z1, z2):
    """The design with G_m's zeros at ``-z1, -z2``, its poles kept, DC gain 1."""
    g = design.mrac.G_m
    k = float(np.prod([-p for p in g.poles]).real / (z1 * z2))
    return replace(design, mrac=replace(design.mrac, G_m=TFSpec((complex(-z1), complex(-z2)), g.poles, k)))


def value(tf, s):
    return tf.gain * np.prod([s - z for z in tf.zeros]) / np.prod([s - p for p in tf.poles])


def ideal_ratio(design, f_hz):
    """``|1 + s^2 G_m H|`` at ``f_hz``: the MRAC's isolation with exact estimates (module docstring)."""
    s = 2j * math.pi * f_hz
    return abs(1.0 + s * s * value(design.mrac.G_m, s) * value(reference_tf(design, "eq2"), s))


def main():
    t_cpu, t_wall, load_before = time.process_time(), time.perf_counter(), os.getloadavg()
    K = statespace_from_dict(controller_dict(load("designs/zhang2005.toml")))
    rec = load("designs/zhang2005_recommended.toml")
    tuned = load("designs/zhang2005_tuned.toml")
    env = rec.extra.get("environment")
    scs = [sim.Scenario.from_spec(tune_scenarios.generate(rec.tuning, rec.plant, 0, "train", i), env)
           for i in range(N)]
    below = np.array([dominant_frequency_hz(sc.disturbance) for sc in scs]) < 8.0
    h = run(rec, scs, K, "hinf")
    hr = np.array([x[0] for x in h])
    h_ok = np.where(np.isfinite(hr), hr, 1.0)
    h_stroke = max(x[1] for x in h)
    rows = []
    for z1 in Z1:
        for z2 in Z2:
            d = with_zeros(tuned, z1, z2)
            o = run(d, scs, K, "hybrid")
            r = np.array([x[0] for x in o])
            q = np.where(np.isfinite(r), r / h_ok, FAIL)
            lq = np.log(q)
            rows.append({"z": (z1, z2), "g": math.exp(lq.mean()), "below": math.exp(lq[below].mean()),
                         "above": math.exp(lq[~below].mean()), "worst": float(q.max()),
                         "n102": int(np.sum(q > 1.02)), "failed": int(np.sum(~np.isfinite(r))),
                         "stroke": float(np.nanmax([x[1] for x in o])),
                         "bw": ReferenceModelFamily.from_tf(d.mrac.G_m).bandwidth_hz(
                             ReferenceModelFamily.from_tf(d.mrac.G_m).paper),
                         "ideal": [ideal_ratio(d, f) for f in F_CHECK]})
            print(rows[-1], flush=True)
    ref = next(x for x in rows if x["z"] == BEFORE)
    ok = [x for x in rows if x["n102"] <= ref["n102"] and x["stroke"] <= h_stroke]
    pick = min(ok, key=lambda x: x["g"])
    cmd = "python benchmarks/bench_gm_zeros.py" + "".join(f" {a}" for a in sys.argv[1:])
    lines = [f"# The zeros of the tuned design's G_m\n\nCommand: `{cmd}` (the method is in the script's docstring).\n",
             f"{N} training scenarios of the default job (seed 0, split train), {int(below.sum())} below 8 Hz; "
             f"H-inf alone failed on {int(np.sum(~np.isfinite(hr)))}, its largest stroke {1e3 * h_stroke:.2f} mm. "
             f"The poles of designs/zhang2005_tuned.toml's G_m kept; (1.6, 100) are the zeros before.\n",
             "| zeros -z1, -z2 (rad/s) | -45 deg bandwidth Hz | overall | below 8 Hz | above 8 Hz | worst | > 1.02 x H-inf "
             "| failed | max stroke mm | ideal MRAC ratio at " + ", ".join(f"{f:g}" for f in F_CHECK) + " Hz |",
             "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for x in rows:
        mark = " **(pick)**" if x is pick else (" (before)" if x is ref else "")
        lines.append(f"| {x['z'][0]:g}, {x['z'][1]:g}{mark} | {x['bw']:.1f} | {x['g']:.4f} | {x['below']:.4f} | "
                     f"{x['above']:.4f} | {x['worst']:.3f} | {x['n102']} | {x['failed']} | {1e3 * x['stroke']:.2f} | "
                     + ", ".join(f"{v:.2f}" for v in x["ideal"]) + " |")
    lines.append(f"\nPick: zeros -{pick['z'][0]:g}, -{pick['z'][1]:g} rad/s (rule: the lowest overall among the candidates "
                 f"with at most {ref['n102']} runs above 1.02, the zeros before's count, and a stroke within H-inf alone's).")
    write_report(lines, OUT, t_cpu, t_wall, load_before)


if __name__ == "__main__":
    main()
