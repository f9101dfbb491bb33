"""Comparison of recomputed outputs with the golden files (used by test_golden.py and capture.py)."""

from __future__ import annotations

import json
import math
from pathlib import Path


def diffs(a, b, path="", rtol=0.0):
    """Every leaf where ``a`` and ``b`` differ by more than ``rtol`` (relative), as (path, a, b)."""
    out = []
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(set(a) | set(b)):
            if k not in a or k not in b:
                out.append((f"{path}.{k}", a.get(k, "<missing>"), b.get(k, "<missing>")))
            else:
                out += diffs(a[k], b[k], f"{path}.{k}", rtol)
    elif isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            out.append((f"{path}[len]", len(a), len(b)))
        else:
            for i, (x, y) in enumerate(zip(a, b)):
                out += diffs(x, y, f"{path}[{i}]", rtol)
    elif isinstance(a, (int, float)) and isinstance(b, (int, float)) and not isinstance(a, bool):
        if not (a == b or (math.isnan(a) and math.isnan(b))
                or abs(a - b) <= rtol * max(abs(a), abs(b))):
            out.append((path, a, b))
    elif a != b:
        out.append((path, a, b))
    return out


def compare_all(res: dict, here: Path, rtol=0.0) -> dict:
    return {name: diffs(json.loads((here / f"{name}.json").read_text()), data, name, rtol)
            for name, data in res.items()}
