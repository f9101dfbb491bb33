"""Wall and CPU time of the paper design's synthesis, LMI vs SLICOT, side by side.

    python benchmarks/bench_hinf_paper_time.py [--repeat 5]

Each method is run ``repeat`` times in this process, alternating, after one
warm-up call each (imports, cvxpy's first canonicalization); the median is
reported.  Run it on a quiet machine: wall time is what the target (< 2 s)
is about.
"""
import argparse
import os
import statistics
import time

import numpy as np

from workbench.design.model import load
from workbench.synthesis.strategy import hinfsyn_lmi, hinfsyn_riccati
from workbench.plant import generalized_plant


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args(argv)
    P = generalized_plant(load("designs/zhang2005.toml"))
    methods = {"workbench hinfsyn_lmi": lambda: hinfsyn_lmi(P, 2, 1),
               "workbench hinfsyn_riccati (preconditioned SB10AD, verified)": lambda: hinfsyn_riccati(P, 2, 1)}
    times = {k: [] for k in methods}
    last = {}
    for f in methods.values():
        f()
    load0 = os.getloadavg()[0]
    for _ in range(args.repeat):
        for k, f in methods.items():
            t, c = time.perf_counter(), time.process_time()
            last[k] = f()
            times[k].append((time.perf_counter() - t, time.process_time() - c))
    load1 = os.getloadavg()[0]
    print(f"load average {load0:.2f} before, {load1:.2f} after; {args.repeat} runs each, median")
    print("| method | status | gamma (verified) | wall s (median) | CPU s (median) | wall s min..max |")
    print("| --- | --- | --- | --- | --- | --- |")
    for k, ts in times.items():
        w = [a for a, _ in ts]
        c = [b for _, b in ts]
        r = last[k]
        print(f"| {k} | {r.status} | {r.gamma:.7f} | {statistics.median(w):.2f} | {statistics.median(c):.2f} | "
              f"{min(w):.2f}..{max(w):.2f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
