"""Artefacts: atomic file writes, JSON encoding of systems, and plots.

Every file is written to a temporary name in the destination folder and
then renamed over the target (:func:`os.replace` is atomic on POSIX), so an
interrupted run never leaves a half-written file. A run's ``report.json``
is written last and lists the SHA-256 of every other artefact it made, so
a later reader can tell a consistent set from a mixture of two runs.

Plotting helpers take ``ax=``, return the artists, and never call
``plt.show()``.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import math
import os
import tempfile
from pathlib import Path

import numpy as np

_UMASK = os.umask(0)
os.umask(_UMASK)

__all__ = ["atomic_write_bytes", "atomic_write_text", "atomic_write_json", "atomic_savefig",
           "statespace_to_dict", "statespace_from_dict", "to_jsonable", "sha256_file",
           "plot_singular_values", "plot_controller_bode"]


@contextlib.contextmanager
def _replacing(path, suffix=".tmp"):
    """Yield a temporary name beside ``path`` (ordinary permissions); on a
    clean exit rename it over ``path`` (atomic on POSIX), on any exception
    or interrupt remove it."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=suffix, dir=path.parent)
    os.close(fd)
    try:
        os.chmod(tmp, 0o666 & ~_UMASK)  # mkstemp makes 0600
        yield tmp
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise


def atomic_write_bytes(path, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically (temp file + rename)."""
    with _replacing(path) as tmp:
        with open(tmp, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
    return Path(path)


def atomic_write_text(path, text: str) -> Path:
    return atomic_write_bytes(path, text.encode("utf-8"))


def to_jsonable(obj):
    """Convert numpy scalars/arrays, complex numbers and non-finite floats
    into JSON-safe values (non-finite floats become strings "inf"/"nan")."""
    if isinstance(obj, dict):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return to_jsonable(obj.tolist())
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (np.bool_,)):
        return bool(obj)
    if isinstance(obj, (float, np.floating)):
        f = float(obj)
        return f if math.isfinite(f) else ("inf" if f > 0 else "-inf" if f < 0 else "nan")
    if isinstance(obj, complex):
        return {"re": to_jsonable(obj.real), "im": to_jsonable(obj.imag)}
    return obj


def atomic_write_json(path, obj) -> Path:
    return atomic_write_text(path, json.dumps(to_jsonable(obj), indent=2, sort_keys=True) + "\n")


def atomic_savefig(fig, path, **kw) -> Path:
    """Save a matplotlib figure atomically."""
    path = Path(path)
    with _replacing(path, suffix=path.suffix) as tmp:  # the suffix tells savefig the format
        fig.savefig(tmp, **kw)
    return path


def sha256_file(path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def statespace_to_dict(sys) -> dict:
    """Matrices, signal names and sample time of a :class:`control.StateSpace`."""
    dt = sys.dt
    return {
        "A": np.asarray(sys.A).tolist(), "B": np.asarray(sys.B).tolist(),
        "C": np.asarray(sys.C).tolist(), "D": np.asarray(sys.D).tolist(),
        "inputs": list(sys.input_labels), "outputs": list(sys.output_labels),
        "dt": 0.0 if dt in (None, 0, False) else (None if dt is True else float(dt)),
        "nstates": int(sys.nstates),
    }


def statespace_from_dict(d: dict):
    """Inverse of :func:`statespace_to_dict`."""
    import control

    n = int(d.get("nstates", len(d["A"])))
    ni, no = len(d["inputs"]), len(d["outputs"])
    A = np.asarray(d["A"], float).reshape(n, n)
    B = np.asarray(d["B"], float).reshape(n, ni)
    C = np.asarray(d["C"], float).reshape(no, n)
    D = np.asarray(d["D"], float).reshape(no, ni)
    dt = d.get("dt", 0.0) or 0
    return control.ss(A, B, C, D, dt, inputs=d["inputs"], outputs=d["outputs"])


def _freq_response(sys, omega):
    """Frequency response (n_freq, outputs, inputs) by dense solves; for a
    discrete system at z = exp(jωT)."""
    A, B, C, D = (np.asarray(x, float) for x in (sys.A, sys.B, sys.C, sys.D))
    n = A.shape[0]
    dt = sys.dt if sys.dt not in (None, 0, True, False) else None
    pts = np.exp(1j * omega * dt) if dt else 1j * omega
    if n == 0:
        return np.repeat(D[None], len(omega), axis=0).astype(complex)
    return np.array([C @ np.linalg.solve(p * np.eye(n) - A, B) + D for p in pts])


def plot_singular_values(closed_loop, gamma=None, *, omega=None, ax=None, label=None, hz=True):
    """Singular values of a closed loop against frequency, with γ marked.

    Returns
    -------
    list of matplotlib artists
    """
    import matplotlib.pyplot as plt

    ax = ax or plt.gca()
    omega = np.logspace(-2, 5, 400) if omega is None else np.asarray(omega)
    H = _freq_response(closed_loop, omega)
    sv = np.linalg.svd(H, compute_uv=False)
    x = omega / (2 * np.pi) if hz else omega
    arts = ax.semilogx(x, 20 * np.log10(np.maximum(sv, 1e-300)), color="C0", lw=1)
    if label:
        arts[0].set_label(label)
    if gamma is not None and math.isfinite(gamma):
        arts.append(ax.axhline(20 * np.log10(gamma), color="C3", ls="--", label=f"γ = {gamma:.4g}"))
    ax.set_xlabel("frequency [Hz]" if hz else "frequency [rad/s]")
    ax.set_ylabel("singular values [dB]")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(loc="best", fontsize="small")
    return arts


def plot_controller_bode(controllers: dict, *, omega=None, axes=None, hz=True):
    """Bode magnitude and phase of each controller channel.

    Parameters
    ----------
    controllers : dict
        ``label -> control.StateSpace`` (continuous or discrete).
    axes : (ax_mag, ax_phase), optional
    """
    import matplotlib.pyplot as plt

    if axes is None:
        _, axes = plt.subplots(2, 1, sharex=True)
    ax_m, ax_p = axes
    arts = []
    for k, (lab, K) in enumerate(controllers.items()):
        om = np.logspace(-2, 5, 400) if omega is None else np.asarray(omega)
        dt = K.dt if K.dt not in (None, 0, True, False) else None
        if dt:
            om = om[om < np.pi / dt]
        H = _freq_response(K, om)
        x = om / (2 * np.pi) if hz else om
        for j in range(H.shape[2]):
            h = H[:, 0, j]
            name = f"{lab}: {K.output_labels[0]} ← {K.input_labels[j]}"
            ls = "-" if j == 0 else "--"
            arts += ax_m.semilogx(x, 20 * np.log10(np.maximum(np.abs(h), 1e-300)), color=f"C{k}", ls=ls, label=name)
            arts += ax_p.semilogx(x, np.degrees(np.unwrap(np.angle(h))), color=f"C{k}", ls=ls)
    ax_m.set_ylabel("magnitude [dB]")
    ax_p.set_ylabel("phase [deg]")
    ax_p.set_xlabel("frequency [Hz]" if hz else "frequency [rad/s]")
    for a in axes:
        a.grid(True, which="both", alpha=0.3)
    ax_m.legend(fontsize="x-small", loc="best")
    return arts
