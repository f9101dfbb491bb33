"""Fuzz the design loader with N seeded random mutations of a design file
and count the outcomes: a valid Design, a clean DesignError, or anything
else (a crash: the number that must be zero).

    python benchmarks/bench_fuzz.py [--n 5000] [--seed 0] [--design designs/zhang2005.toml]
"""

from __future__ import annotations

import argparse
import copy
import json
import random
import sys
import time
import tomllib
import traceback
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from workbench.design.model import from_dict  # noqa: E402
from workbench.errors import DesignError  # noqa: E402

JUNK = [0, -1, 1, -1.0, 0.0, 1e300, -1e300, float("nan"), float("inf"), True, "x", "", [], {}, [1.0],
        [[1.0, 2.0]], [[0.5, 3.0]], {"num": [1.0, 0.0, 0.0], "den": [1.0]}, {"zeros": [], "poles": [1.0], "gain": 1.0},
        {"num": [1.0], "den": [1.0, -1.0]}, [1, 1], [[1, 1], [4, 2]], [[0, 0]], [-1, 0], 1e-300, 2.0e11]


def paths(node, prefix=()):
    out = []
    items = node.items() if isinstance(node, dict) else enumerate(node) if isinstance(node, list) else ()
    for k, v in items:
        out.append(prefix + (k,))
        out += paths(v, prefix + (k,))
    return out


def mutate(tree, rng):
    for _ in range(rng.randint(1, 3)):
        ps = paths(tree)
        if not ps:
            return
        p = rng.choice(ps)
        parent = tree
        for k in p[:-1]:
            parent = parent[k]
        op = rng.choice(["replace", "replace", "delete", "add", "scale"])
        key = p[-1]
        if op == "replace":
            parent[key] = copy.deepcopy(rng.choice(JUNK))
        elif op == "delete":
            del parent[key]
        elif op == "add":
            if isinstance(parent, dict):
                parent[f"{key}_x"] = rng.choice(JUNK)
            else:
                parent.append(copy.deepcopy(rng.choice(JUNK)))
        elif op == "scale" and isinstance(parent[key], (int, float)) and not isinstance(parent[key], bool):
            parent[key] = parent[key] * rng.choice([-1, 0, 1e-9, 1e9, -0.5])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--n", type=int, default=5000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--design", default=str(ROOT / "designs" / "zhang2005.toml"))
    ap.add_argument("--json", default=None, help="write counts here")
    a = ap.parse_args(argv)
    base = tomllib.loads(Path(a.design).read_text())
    rng = random.Random(a.seed)
    counts = {"tried": 0, "valid": 0, "design_error": 0, "crash": 0}
    crashes = []
    t0 = time.perf_counter()
    for _ in range(a.n):
        tree = copy.deepcopy(base)
        mutate(tree, rng)
        counts["tried"] += 1
        try:
            from_dict(tree)
            counts["valid"] += 1
        except DesignError:
            counts["design_error"] += 1
        except Exception:  # noqa: BLE001 - counting crashes is the point
            counts["crash"] += 1
            crashes.append(traceback.format_exc(limit=3))
    counts["seconds"] = round(time.perf_counter() - t0, 2)
    print(json.dumps(counts))
    for c in crashes[:5]:
        print(c, file=sys.stderr)
    if a.json:
        Path(a.json).write_text(json.dumps(counts, indent=2) + "\n")
    return 1 if counts["crash"] else 0


if __name__ == "__main__":
    sys.exit(main())
