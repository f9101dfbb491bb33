"""COMPleib problems (the JSON files in ``data/compleib`` beside this module, with their
README and source attribution) as generalized plants.

Convention of the files: ``dx = A x + B1 w + B2 u``, ``z = C1 x + D11 w + D12 u``,
``y = C2 x + D21 w`` (``D22 = 0``); empty matrices keep their stated shape.
"""

from __future__ import annotations

import json
from pathlib import Path

import control
import numpy as np

__all__ = ["COMPLEIB_DIR", "load_problem", "reference"]

COMPLEIB_DIR = Path(__file__).resolve().parent / "data" / "compleib"


def load_problem(path) -> tuple:
    """``(P, nmeas, ncon)`` of one ``NAME.json`` file.

    Parameters
    ----------
    path : str or path-like
        A problem name of the bundled set (``"NN3"``) or the path of a ``NAME.json`` file.

    Returns
    -------
    P : control.StateSpace
        Inputs ``[w; u]``, outputs ``[z; y]`` (python-control's hinfsyn convention).
    nmeas, ncon : int
    """
    p = Path(path)
    if not p.suffix and not p.exists():
        p = COMPLEIB_DIR / f"{path}.json"
    d = json.loads(p.read_text())
    sh = d["shapes"]

    def M(k):
        r, c = sh[k]
        return np.array(d[k], dtype=float).reshape(r, c) if r * c else np.zeros((r, c))

    A, B1, B2, C1, C2, D11, D12, D21 = (M(k) for k in ("A", "B1", "B2", "C1", "C2", "D11", "D12", "D21"))
    D22 = np.zeros((C2.shape[0], B2.shape[1]))
    P = control.ss(A, np.hstack([B1, B2]), np.vstack([C1, C2]), np.block([[D11, D12], [D21, D22]]))
    return P, C2.shape[0], B2.shape[1]


def reference(name: str | None = None):
    """The ``reference.json`` entry of problem ``name`` (all entries, a list, when ``name`` is None)."""
    entries = json.loads((COMPLEIB_DIR / "reference.json").read_text())
    if name is None:
        return entries
    for e in entries:
        if e["name"] == name:
            return e
    raise KeyError(f"no COMPleib problem named {name!r} in {COMPLEIB_DIR}")
