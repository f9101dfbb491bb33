"""CPU time of the 1024 x 2 s hybrid batch (numpy), for A/B comparisons of two trees.

    OMP_NUM_THREADS=1 python benchmarks/bench_sim_batch_ab.py [--runs 2] [--batch 1024]

Run it alternately on two trees in one time window (the older one from a git
worktree: ``cd WT && PYTHONPATH=WT python benchmarks/bench_sim_batch_ab.py``);
this machine's speed drifts by about 15 % between runs, so only interleaved
runs compare.  Prints the minimum CPU time over ``--runs`` runs after a
warm-up on 8 scenarios.  A benchmark, not a test: nothing is asserted.
"""
import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import time  # noqa: E402

from workbench.design.model import load  # noqa: E402
from workbench.sim import Scenario  # noqa: E402
from workbench.sim.engine import run_batch  # noqa: E402
from workbench.sim.hinf_ctrl import builtin_controller  # noqa: E402


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=2)
    ap.add_argument("--batch", type=int, default=1024)
    a = ap.parse_args(argv)
    d = load("designs/zhang2005.toml")
    K = builtin_controller(d)
    sc = Scenario.from_design(d, "fig14", duration_s=30.0, metric_window_s=None)   # as bench_sim.py
    scb = [sc.with_(duration_s=2.0, noise_seed=i) for i in range(a.batch)]
    run_batch(d, scb[:8], K, record=False)
    cpu = []
    for _ in range(a.runs):
        c0 = time.process_time()
        run_batch(d, scb, K, record=False)
        cpu.append(time.process_time() - c0)
    best = min(cpu)
    print(f"batch {a.batch} x 2 s: CPU {best:.3f} s (min of {a.runs}), {a.batch * 2.0 / best:.1f}x real time")


if __name__ == "__main__":
    main()
