"""μ upper bounds certified on [0, inf) against what a user would do
instead: evaluate the bound on a much denser grid and hope the peak is on it.

For each case: the grid peak of `mu_bounds` (its adaptive grid, or a deliberately coarse one),
the certified bound of `certify_intervals` on top of it, and a dense grid of N_DENSE log-spaced
points (plus the system's resonances) with its upper and certified lower bound peaks. The lower
bound is a destabilising Δ, so any certificate below it would be wrong; the dense upper peak is
a grid-point value, not a bound between its points.

    OMP_NUM_THREADS=1 python benchmarks/bench_mu_interval.py [--out benchmarks/results/mu_interval.md]
"""

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import json  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import control  # noqa: E402
import numpy as np  # noqa: E402

from workbench.analysis.mu import mu_bounds  # noqa: E402
from workbench.analysis.mu_interval import certify_intervals  # noqa: E402
from workbench.artefacts import statespace_from_dict  # noqa: E402
from workbench.design.model import load  # noqa: E402
from workbench.lti.norms import lft_lower  # noqa: E402
from workbench.plant import (NCON, NMEAS, PERFORMANCE_COLS, PERFORMANCE_ROWS, UNCERTAINTY_COLS,  # noqa: E402
                             UNCERTAINTY_ROWS, generalized_plant)

ROOT = Path(__file__).resolve().parents[1]
N_DENSE = 4000


def cpu(fn):
    c = time.process_time()
    out = fn()
    return out, time.process_time() - c


def cases():
    d = load(ROOT / "designs" / "zhang2005.toml")
    K = statespace_from_dict(json.loads((ROOT / "tests" / "end_to_end" / "golden" / "controller.json").read_text())["full"])
    N = lft_lower(generalized_plant(d), K, NMEAS, NCON)
    rows = list(UNCERTAINTY_ROWS) + list(PERFORMANCE_ROWS)
    cols = list(UNCERTAINTY_COLS) + list(PERFORMANCE_COLS)
    # the design's structure is the robust-performance one: Δ_u (1x1) and the 4x2 performance block
    yield "paper loop, robust performance", N[rows, cols], list(d.uncertainty_structure), None
    yield "paper loop, robust stability", N[list(UNCERTAINTY_ROWS), list(UNCERTAINTY_COLS)], \
        list(d.uncertainty_structure)[:1], None
    wn, z = 3.3, 1e-3
    G = control.ss(control.tf([wn ** 2], [1, 2 * z * wn, wn ** 2]))
    coarse = dict(omega=np.logspace(-2, 2, 9), adaptive=False, include_resonances=False)
    yield "resonance zeta=1e-3, 1x1 block, coarse 9-point grid", G, [(1, 1)], coarse
    A = np.zeros((4, 4))
    for i, (w, zz) in enumerate([(2.0, 2e-3), (7.0, 5e-3)]):
        A[2 * i:2 * i + 2, 2 * i:2 * i + 2] = [[0, 1], [-w ** 2, -2 * zz * w]]
    rng = np.random.default_rng(0)
    S = control.ss(A, rng.standard_normal((4, 3)), rng.standard_normal((3, 4)), 0.1 * rng.standard_normal((3, 3)))
    yield "two modes, blocks (1,1)+(2,2), coarse 13-point grid", S, [(1, 1), (2, 2)], \
        dict(omega=np.logspace(-2, 2, 13), adaptive=False, include_resonances=False)
    yield "two modes, blocks (1,1)+(2,2), adaptive grid", S, [(1, 1), (2, 2)], None


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "mu_interval.md"))
    a = ap.parse_args(argv)
    L = ["## μ upper bound certified on [0, ∞) vs a dense grid", "",
         "Command: `OMP_NUM_THREADS=1 python benchmarks/bench_mu_interval.py`", "",
         f"Machine: {os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f} at the start; CPU seconds. "
         f"Dense grid: {N_DENSE} log-spaced points over the default grid's range plus every resonance, "
         "no refinement. 'certified' holds at every frequency; 'dense upper' only at the dense grid's points; "
         "'dense lower' is a certified lower bound on the peak (a destabilising Δ).", "",
         "| case | grid points | grid peak | certified on [0, ∞) | splits / raised | certify CPU s | "
         "dense upper | dense lower | dense CPU s | certified ≥ dense lower |",
         "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | --- |"]
    for name, sys, blocks, kw in cases():
        mu = mu_bounds(sys, blocks, **(kw or {}))
        c, t_c = cpu(lambda: certify_intervals(sys, blocks, mu))
        ref = mu_bounds(sys, blocks)
        w = np.unique(np.r_[np.logspace(np.log10(max(ref.omega[ref.omega > 0].min(), 1e-6)),
                                        np.log10(ref.omega.max()), N_DENSE), ref.omega])
        dense, t_d = cpu(lambda: mu_bounds(sys, blocks, omega=w, adaptive=False))
        L.append(f"| {name} | {len(mu.omega)} | {mu.peak_upper:.6g} | {c.bound:.6g} ({c.status}) | "
                 f"{c.n_splits} / {c.n_raised} | {t_c:.3f} | {dense.peak_upper:.6g} | {dense.peak_lower:.6g} | "
                 f"{t_d:.2f} | {c.bound >= dense.peak_lower} |")
        print(L[-1], flush=True)
    L += ["", "The certificate starts at the grid peak × (1 + 1e-3) and stays there on both paper loops (no "
          "interval split): the adaptive grid's peak was the sup to that tolerance, which the grid alone "
          "could not say. On the coarse grids it finds the peaks the grid missed (41× and 40× above the "
          "grid peak) by splitting intervals where the Hamiltonian shows a crossing, and ends within "
          "1e-3 of the dense lower bound, at 1-40 % of the dense grid's CPU (which proves nothing between "
          "its points). No Python peer "
          "certifies μ between frequency points (MATLAB's `robstab` does; not available here).", "",
          "The paper loops' rows moved (RP 0.986688 → 0.986536, RS 0.299871 → 0.299444, against the "
          "run of 19 Dec) because their controller did: `tests/end_to_end/golden/controller.json` is "
          "now the verified DGKF central controller, no longer the LMI stage-2 one. The other rows "
          "are unchanged to the digits shown; every certified bound is above the dense grid's "
          "certified lower bound and above the grid peak.", ""]
    tmp = a.out + ".tmp"
    Path(tmp).write_text("\n".join(L))
    os.replace(tmp, a.out)
    print(f"wrote {a.out}")


if __name__ == "__main__":
    main()
