"""A fingerprint of everything a loop's generated C source is a function of.

The compiled simulator's library is found on disk by a hash of its C source
(:func:`workbench.sim.codegen.library`), and making the source takes the casadi trace of the
step and the C generation (~25 ms, and casadi's import, ~20 ms): most of a 30 s run's set-up once
the library exists. The source is a pure function of the :class:`~workbench.sim.step.Loop`'s
state, of the simulator's code and of casadi's version, so a hash of those finds the library
without making the source. A value the hash cannot read (a function, an unknown object) gives no
fingerprint, and the caller traces as before.

An object of the package that the trace reads only in part says which part with a method
``trace_identity()`` (hashed in place of its attributes): the batch's truth plants (the trace
reads their padded order; each row's matrices are per-chunk parameters) and engage_check's
predictor (the engine's, never traced). Without it a Monte Carlo task's loop, whose truth plants
and predictor are its own, was traced again in every task (~0.07 s each).
"""

from __future__ import annotations

import dataclasses
import enum
import hashlib
import importlib.util
import os
import sys
from pathlib import Path, PurePath

import numpy as np
import scipy

__all__ = ["loop_fingerprint"]

_CODE: dict = {}


class _Unreadable(Exception):
    pass


def _code_identity() -> str:
    """The simulator's and the LTI layer's source files, casadi's installation (size and
    modification time of its entry modules and compiled core; casadi is not imported), Python's,
    numpy's and scipy's versions, hashed once per process."""
    if "id" not in _CODE:
        h = hashlib.sha256()
        pkg = Path(__file__).resolve().parents[1]
        for sub in ("sim", "lti"):
            for f in sorted((pkg / sub).glob("*.py")):
                h.update(f.name.encode())
                h.update(f.read_bytes())
        spec = importlib.util.find_spec("casadi")
        if spec is None or not spec.origin:
            h.update(b"no casadi")
        else:
            # its entry module and its compiled core (any reinstall rewrites them; the ~250 other
            # files of the package, plugins and headers, do not change what the trace builds)
            for e in sorted(os.scandir(Path(spec.origin).parent), key=lambda e: e.name):
                if e.name in ("__init__.py", "casadi.py") or (e.name.startswith(("_casadi", "libcasadi."))
                                                             and ".so" in e.name):
                    st = e.stat()
                    h.update(f"{e.name}:{st.st_size}:{st.st_mtime_ns}".encode())
        # constants the trace derives with numpy/scipy (discretizations, the RST design) could
        # differ in their last bits between versions: those versions are part of the identity
        h.update(f"{sys.version}|{np.__version__}|{scipy.__version__}".encode())
        _CODE["id"] = h.hexdigest()
    return _CODE["id"]


def _feed(h, obj, path):
    """Feed ``obj`` to the hash, tagged by type, recursively; ``path``: ids being visited."""
    if obj is None or isinstance(obj, (bool, int, str, bytes)):
        h.update(f"{type(obj).__name__}:{obj!r};".encode())
        return
    if isinstance(obj, float):
        h.update(f"f:{obj.hex()};".encode())
        return
    if isinstance(obj, (np.ndarray, np.generic)):
        a = np.asarray(obj)
        if a.dtype == object:
            raise _Unreadable("object array")
        h.update(f"a:{a.dtype.str}:{a.shape};".encode())
        h.update(np.ascontiguousarray(a).tobytes())
        return
    if isinstance(obj, (enum.Enum, PurePath, complex)):
        h.update(f"{type(obj).__name__}:{obj!r};".encode())
        return
    if isinstance(obj, slice):
        h.update(b"slice;")
        for v in (obj.start, obj.stop, obj.step):
            _feed(h, v, path)
        return
    if type(obj).__module__.startswith("workbench.") and callable(getattr(type(obj), "trace_identity", None)):
        # what the trace reads of it (module docstring)
        h.update(f"ti:{type(obj).__module__}.{type(obj).__qualname__};".encode())
        _feed(h, obj.trace_identity(), path)
        return
    if id(obj) in path:
        raise _Unreadable("a cycle")
    path.add(id(obj))
    try:
        if isinstance(obj, (tuple, list)):
            h.update(f"{type(obj).__name__}[{len(obj)}];".encode())
            for v in obj:
                _feed(h, v, path)
        elif isinstance(obj, dict):
            h.update(f"dict[{len(obj)}];".encode())
            for k in sorted(obj, key=repr):
                _feed(h, k, path)
                _feed(h, obj[k], path)
        elif isinstance(obj, (set, frozenset)):
            h.update(f"set[{len(obj)}];".encode())
            for v in sorted(obj, key=repr):
                _feed(h, v, path)
        elif dataclasses.is_dataclass(obj) and not isinstance(obj, type):
            h.update(f"dc:{type(obj).__module__}.{type(obj).__qualname__};".encode())
            for f in dataclasses.fields(obj):
                h.update(f.name.encode())
                _feed(h, getattr(obj, f.name), path)
        elif hasattr(obj, "__dict__") and not callable(obj) and type(obj).__module__.startswith("workbench."):
            h.update(f"obj:{type(obj).__module__}.{type(obj).__qualname__};".encode())
            for k in sorted(vars(obj)):
                h.update(k.encode())
                _feed(h, vars(obj)[k], path)
        else:
            raise _Unreadable(type(obj).__qualname__)
    finally:
        path.discard(id(obj))


def loop_fingerprint(L) -> str | None:
    """Hex digest of loop ``L``'s whole state and the code that traces it, or None when ``L``
    holds a value it cannot read (see the module docstring)."""
    h = hashlib.sha256(_code_identity().encode())
    try:
        _feed(h, L, set())
    except _Unreadable:
        return None
    return h.hexdigest()[:32]
