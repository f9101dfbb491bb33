"""Random generalized plants through hinfsyn_lmi and random matrices through
mu_bounds; count verified / honest-failure / silent-wrong outcomes.

    python benchmarks/bench_properties.py [--hinf 100] [--mu 2000] [--seed 0]

A "silent wrong" answer is a result with ok=True whose independently
recomputed closed-loop norm exceeds gamma_lmi*(1+1e-3) or whose loop is
unstable (H-inf), or an upper bound below a certified lower bound (mu).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import control
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from workbench.synthesis.strategy import hinfsyn_lmi  # noqa: E402
from workbench.analysis.mu import mu_bounds  # noqa: E402
from workbench.lti.norms import hinf_norm, is_stable, lft_lower  # noqa: E402


def random_plant(rng):
    n = int(rng.integers(1, 6))
    nw, nz, nu, ny = (int(rng.integers(1, 3)) for _ in range(4))
    A = rng.standard_normal((n, n)) + rng.uniform(-2.0, 0.5) * np.eye(n)
    B = rng.standard_normal((n, nw + nu))
    C = rng.standard_normal((nz + ny, n))
    D = np.zeros((nz + ny, nw + nu))
    if rng.random() < 0.5:
        D[:nz, :nw] = 0.3 * rng.standard_normal((nz, nw))
    if rng.random() < 0.5:
        D[:nz, nw:] = rng.standard_normal((nz, nu))
    if rng.random() < 0.5:
        D[nz:, :nw] = rng.standard_normal((ny, nw))
    return control.ss(A, B, C, D), ny, nu


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--hinf", type=int, default=100)
    ap.add_argument("--mu", type=int, default=2000)
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args(argv)
    rng = np.random.default_rng(a.seed)
    h = {"tried": 0, "verified": 0, "not_ok": 0, "silent_wrong": 0}
    t0 = time.perf_counter()
    for _ in range(a.hinf):
        P, ny, nu = random_plant(rng)
        r = hinfsyn_lmi(P, ny, nu)
        h["tried"] += 1
        if not r.ok:
            h["not_ok"] += 1
            continue
        cl = lft_lower(P, r.K, ny, nu)
        if is_stable(cl) and hinf_norm(cl).value <= r.gamma_lmi * (1 + 1e-3):
            h["verified"] += 1
        else:
            h["silent_wrong"] += 1
    h["seconds"] = round(time.perf_counter() - t0, 1)
    m = {"tried": 0, "upper_ge_lower": 0, "violations": 0}
    t0 = time.perf_counter()
    structures = [[(1, 1), (4, 2)], [(1, 1)] * 3, [(2, 2), (1, 2)], [(2, 0), (1, 1)], [(1, 1)] * 4]
    for k in range(a.mu):
        bs = structures[k % len(structures)]
        rows = sum(c if c else abs(r) for r, c in bs)
        cols = sum(abs(r) for r, c in bs)
        M = rng.standard_normal((rows, cols)) + 1j * rng.standard_normal((rows, cols))
        try:
            res = mu_bounds(M, bs)
            ok = bool(res.upper[0] >= res.lower[0])
        except AssertionError:
            ok = False
        m["tried"] += 1
        m["upper_ge_lower" if ok else "violations"] += 1
    m["seconds"] = round(time.perf_counter() - t0, 1)
    print(json.dumps({"hinfsyn_lmi": h, "mu_bounds": m}))
    return 1 if h["silent_wrong"] or m["violations"] else 0


if __name__ == "__main__":
    sys.exit(main())
