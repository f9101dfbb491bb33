"""Compiled vs numpy on every draw of the default Monte Carlo (``simulate --monte-carlo 1024``:
``designs/zhang2005_tuned.toml``, 1024 held-out draws of 15 s, each paired with H-inf alone), and
each draw's compiled entry in tasks of another size (a draw's numbers must not depend on the draws
beside it).

Two steps, because the numpy reference costs ~1.5-2 CPU s a draw (about an hour of CPU for 1024):

``python benchmarks/bench_parity.py --numpy LO HI OUT.json [--chunk 64]``
    the numpy entries (``montecarlo.run_task``, backend ``numpy``) of draws LO..HI-1 in tasks of
    ``--chunk`` draws, written to OUT.json after each task (run several of these side by side);
``python benchmarks/bench_parity.py --report NUMPY.json [NUMPY.json ...]``
    the compiled entries of the same draws (tasks of 128 as the command's default on two cores, and
    of 1024, and of 3), compared with the numpy ones: switch times and statuses identical, the worst
    relative difference of each metric; written to ``benchmarks/results/parity.md`` (above the
    earlier sections, which are kept).

``--controller FILE``: the H-inf controller (default: the design's cached ``synthesize`` result,
as the command uses). Run with ``OMP_NUM_THREADS=1``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path

import workbench.threads  # noqa: F401  (one BLAS thread)
from workbench.artefacts import statespace_to_dict
from workbench.cli.cache import controller_path
from workbench.cli.simulate import load_controller
from workbench.design.model import design_hash, load
from workbench.design.tuning import tuning_spec
from workbench.sim import montecarlo
from workbench.tune import scenarios as gen

ROOT = Path(__file__).resolve().parents[1]
DESIGN = ROOT / "designs" / "zhang2005_tuned.toml"
OUT = ROOT / "benchmarks" / "results" / "parity.md"
METRICS = ("isolation", "stroke_m", "saturation_time_s", "isolation_hinf", "stroke_m_hinf", "vs_hinf")
TOL = 1e-9          # the stated tolerance of compiled vs numpy (relative, every metric)


def _setup(controller):
    design = load(DESIGN)
    K = load_controller(controller or controller_path(design))
    spec = tuning_spec(design)
    base = {"design_path": str(DESIGN), "design_hash": design_hash(design), "controller": statespace_to_dict(K),
            "mode": "hybrid", "paired": True}
    return design, spec, base


def entries(design, spec, base, idx, backend, chunk):
    """``{name: entry}`` of draws ``idx`` run by ``montecarlo.run_task`` in tasks of ``chunk``."""
    specs = [gen.generate(spec, design.plant, spec.seed, "validate", i) for i in idx]
    out = {}
    for i in range(0, len(specs), chunk):
        g = specs[i:i + chunk]
        got = montecarlo.run_task(dict(base, backend=backend, scenarios=[[s.name, gen.to_table(s)] for s in g]))
        out.update({s.name: e for s, e in zip(g, got)})
    return out


def compare(a, b):
    """Switch times / statuses that differ, metric values equal bit for bit (of all), and the
    worst relative difference of each metric with the draw it is on."""
    n_sw, n_bit, n_all = 0, 0, 0
    worst = {m: (0.0, None) for m in METRICS}
    for name in a:
        x, y = a[name], b[name]
        if x["switch_times_s"] != y["switch_times_s"] or x["status"] != y["status"]:
            n_sw += 1
        for m in METRICS:
            u, v = float(x[m]), float(y[m])
            n_all += 1
            if u == v or (math.isnan(u) and math.isnan(v)):
                n_bit += 1
                continue
            r = abs(u - v) / max(abs(u), abs(v))
            if r > worst[m][0]:
                worst[m] = (r, name)
    return n_sw, n_bit, n_all, worst


def report(files, controller):
    design, spec, base = _setup(controller)
    ref = {}
    for f in files:
        ref.update(json.loads(Path(f).read_text()))
    idx = sorted(int(n.split("-")[1]) for n in ref)       # validate-0004 / validate-0004-out (outside the box)
    rows, cpu = [], {}
    runs = {}
    for label, chunk in (("tasks of 128 (the command's default on 2 cores)", 128), ("one task of 1024", 1024),
                         ("tasks of 3", 3)):
        c = time.process_time()
        runs[label] = entries(design, spec, base, idx, "auto", chunk)
        cpu[label] = time.process_time() - c
    first = next(iter(runs))
    n_sw, n_bit, n_all, worst = compare(ref, runs[first])
    L = [f"## Compiled vs numpy on every draw of the default Monte Carlo", "",
         "Command: `OMP_NUM_THREADS=1 python benchmarks/bench_parity.py --numpy LO HI FILE` (numpy entries, "
         "several side by side), then `python benchmarks/bench_parity.py --report FILE ...` (this section)", "",
         f"`uptime` at the end: {os.popen('uptime').read().strip()}", "",
         f"Draws: {idx[0]} .. {idx[-1]} of the validate split ({len(idx)}) of `{DESIGN.name}` (15 s each, paired "
         f"with H-inf alone), the design's synthesized controller; numpy in tasks of 64 draws, compiled "
         f"({first}: {cpu[first]:.1f} CPU s).", "",
         f"Switch times or statuses that differ: **{n_sw}** of {len(idx)}; metric values bit-identical: "
         f"{n_bit} of {n_all}.", "",
         "| metric | worst relative difference | draw | within 1e-9 |", "| --- | ---: | --- | --- |"]
    for m in METRICS:
        r, name = worst[m]
        L.append(f"| {m} | {r:.3g} | {name or '-'} | {'yes' if r <= TOL else 'no'} |")
    L += ["", "A draw's compiled entry in tasks of other sizes (batch composition), against the "
          f"{first}:", "", "| tasks | CPU s | switch times differ | metric values bit-identical | worst relative |",
          "| --- | ---: | ---: | ---: | ---: |"]
    for label in runs:
        if label == first:
            continue
        s, nb, na, w = compare(runs[first], runs[label])
        L.append(f"| {label} | {cpu[label]:.1f} | {s} | {nb} / {na} | {max(v[0] for v in w.values()):.3g} |")
    text = "\n".join(L) + "\n"
    old = OUT.read_text() if OUT.exists() else ""
    mark = "(Sections below are earlier results.)"
    if mark in old:
        old = old[old.index(mark) + len(mark):]
    OUT.write_text(text + "\n" + mark + "\n\n" + old.lstrip("\n"))
    print(text)


def numpy_part(lo, hi, out, chunk, controller):
    design, spec, base = _setup(controller)
    got = {}
    for i in range(lo, hi, chunk):
        c = time.process_time()
        got.update(entries(design, spec, base, list(range(i, min(i + chunk, hi))), "numpy", chunk))
        Path(out).write_text(json.dumps(got))
        print(f"draws {i}..{min(i + chunk, hi) - 1}: {time.process_time() - c:.1f} CPU s", flush=True)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--numpy", nargs=3, metavar=("LO", "HI", "OUT"))
    ap.add_argument("--chunk", type=int, default=64)
    ap.add_argument("--report", nargs="+", metavar="NUMPY_JSON")
    ap.add_argument("--controller")
    a = ap.parse_args(argv)
    if a.numpy:
        numpy_part(int(a.numpy[0]), int(a.numpy[1]), a.numpy[2], a.chunk, a.controller)
    elif a.report:
        report(a.report, a.controller)
    else:
        ap.error("give --numpy LO HI OUT or --report FILE ...")
    return 0


if __name__ == "__main__":
    sys.exit(main())
