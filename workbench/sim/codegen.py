"""C code of the loop, compiled once per loop structure and cached on disk.

:func:`library` turns the casadi trace of :func:`~workbench.sim.step.loop_step`
(:func:`~workbench.sim.compiled.symbolic_step`) into a shared library: casadi's
code generator writes the step as straight-line C, :data:`DRIVER` adds the loop
that runs it over whole RST chunks for every scenario of a batch (and on over the
following chunks while nothing needs Python: no re-solve, no plant jump, no
divergence, see :class:`~workbench.sim.compiled.CompiledRunner`), and the system
C compiler builds it.

The library is cached under :func:`workbench.artefacts.user_cache_dir` ``/sim``,
named by the SHA-256 of everything that determines it: the generated C source
(which holds the loop's sizes, options and constants), casadi's version, the
compiler's path, size and modification time, and :data:`FLAGS`. A second run with
the same loop loads the library without compiling. It is built under a temporary
name in the cache folder and renamed (atomic on POSIX): Dask workers compiling the
same hash at once each rename a complete library, and a reader never loads half of
one.

Without a C compiler (or when compiling fails) :func:`library` returns None with a
reason, and the caller falls back to casadi's virtual machine.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import platform
import shutil
import subprocess
import tempfile
from pathlib import Path

from workbench.artefacts import user_cache_dir

__all__ = ["FLAGS", "find_compiler", "library", "source", "cache_folder"]

# -ffp-contract=off: no fused multiply-add, so every product and sum is rounded on its own as in
# casadi's virtual machine (the library computes the VM's numbers, bit for bit, and the golden
# simulate outputs stay); no -ffast-math for the same reason; no -march=native so that a cache
# folder shared by the machines of a cluster holds libraries each of them can load.
FLAGS = ("-O3", "-ffp-contract=off", "-fPIC", "-shared")

# The chunk driver (C). The casadi-generated `loop_step(arg, res, iw, w, mem)` precedes it.
# Layouts: S (B, NS) state rows per scenario; X (NX, B, N) exogenous signals; P (B, NP) packed
# per-chunk parameters; O (NO, B, N) recorded outputs or NULL; thsol (B, 3) the estimates the RST
# controllers were solved at; ts (3) the nominal theta; jump (n_chunks) 1 where a plant jumps.
DRIVER = r"""
#include <string.h>

static const long WB_FIN[] = {%(fin)s};

CASADI_SYMBOL_EXPORT long wb_run(long B, long N, const long* bounds, long n_chunks, long c0,
                                 long max_chunks, double* S, const double* X, const double* P,
                                 double* O, const double* thsol, const double* ts, double rel,
                                 double limit, const unsigned char* jump)
{
  double x[%(nx)d], sn[%(ns)d], o[%(no)d], w[%(sz_w)d];
  casadi_int iw[%(sz_iw)d];
  const casadi_real* arg[3];
  casadi_real* res[2];
  long c = c0, done = 0;
  for (;;) {
    long k0 = bounds[c], k1 = bounds[c + 1];
    for (long b = 0; b < B; b++) {
      double* s = S + b * %(ns)d;
      arg[0] = s; arg[1] = x; arg[2] = P + b * %(np)d; res[0] = sn; res[1] = o;
      for (long k = k0; k < k1; k++) {
        for (int j = 0; j < %(nx)d; j++) x[j] = X[(j * B + b) * N + k];
        loop_step(arg, res, iw, w, 0);
        memcpy(s, sn, sizeof sn);
        if (O) for (int j = 0; j < %(no)d; j++) O[(j * B + b) * N + k] = o[j];
      }
    }
    c++; done++;
    if (c >= n_chunks || done >= max_chunks || jump[c]) break;
    int stop = 0;
    for (long b = 0; b < B && !stop; b++) {
      const double* s = S + b * %(ns)d;
      /* the engine's divergence check: non-finite xp, th, xK, xC1 or |x_r| beyond the limit */
      for (unsigned j = 0; j < sizeof WB_FIN / sizeof WB_FIN[0]; j++) if (!isfinite(s[WB_FIN[j]])) stop = 1;
      if (fabs(s[%(xp)d]) > limit) stop = 1;
      /* the engine's re-solve trigger, the same operations in the same order */
      for (int j = 0; j < 3; j++)
        if (fabs(s[%(th)d + j] * ts[j] - thsol[b * 3 + j]) / fabs(ts[j]) > rel) stop = 1;
    }
    if (stop) break;
  }
  return done;
}
"""


def find_compiler():
    """Path of the C compiler: ``$CC``, else ``cc``, ``gcc`` or ``clang`` on the PATH; None if none."""
    for name in filter(None, (os.environ.get("CC"), "cc", "gcc", "clang")):
        path = shutil.which(name)
        if path:
            return path
    return None


def cache_folder() -> Path:
    """Where the compiled libraries are kept."""
    return user_cache_dir() / "sim"


def source(F, L) -> str:
    """C source of the step function ``F`` (casadi) and of the chunk driver for loop ``L``."""
    import casadi as ca  # heavy; only the compiled path needs it

    cg = ca.CodeGenerator("wb_loop", {"with_header": False, "casadi_real": "double",
                                      "casadi_int": "long long int"})
    cg.add(F)
    off, i = {}, 0
    for k, n in L.sizes.items():
        off[k] = (i, n)
        i += n
    fin = [off[k][0] + j for k in ("xp", "th", "xK", "xC1") for j in range(off[k][1])]
    drv = DRIVER % {"fin": ", ".join(map(str, fin)) or "0", "ns": F.nnz_in(0), "nx": F.nnz_in(1),
                    "np": F.nnz_in(2), "no": F.nnz_out(1), "sz_w": F.sz_w() + 1, "sz_iw": F.sz_iw() + 1, "xp": off["xp"][0], "th": off["th"][0]}
    return cg.dump() + drv


def _key(src: str, cc: str) -> str:
    import casadi as ca  # heavy; only the compiled path needs it

    st = os.stat(cc)
    ident = "\n".join([src, ca.__version__, cc, str(st.st_size), str(st.st_mtime_ns), " ".join(FLAGS),
                       platform.machine(), platform.system()])
    return hashlib.sha256(ident.encode()).hexdigest()[:32]


_LOADED: dict = {}


def library(F, L):
    """The compiled library of loop ``L`` (step function ``F``), built on a cache miss.

    Returns
    -------
    (ctypes.CDLL or None, str)
        The library and its path, or None and why not (no compiler, compiler error).
    """
    cc = find_compiler()
    if cc is None:
        return None, "no C compiler found ($CC, cc, gcc, clang)"
    src = source(F, L)
    key = _key(src, cc)
    if key in _LOADED:
        return _LOADED[key]
    folder = cache_folder()
    target = folder / f"loop_{key}.so"
    if not target.exists():
        try:
            folder.mkdir(parents=True, exist_ok=True)
            with tempfile.TemporaryDirectory(dir=folder, prefix=".build-") as tmp:
                c_file = Path(tmp) / "loop.c"
                c_file.write_text(src)
                so = Path(tmp) / "loop.so"
                p = subprocess.run([cc, *FLAGS, "-o", str(so), str(c_file), "-lm"], capture_output=True,
                                   text=True, timeout=300)
                if p.returncode != 0:
                    return None, f"{cc} failed: {p.stderr.strip().splitlines()[-1] if p.stderr.strip() else p.returncode}"
                os.replace(so, target)       # atomic: concurrent builders each rename a whole library
        except (OSError, subprocess.SubprocessError) as exc:
            return None, f"could not build the simulator library in {folder}: {exc}"
    lib = ctypes.CDLL(str(target))
    fn = lib.wb_run
    dp, lp = ctypes.c_void_p, ctypes.c_long
    fn.argtypes = [lp, lp, dp, lp, lp, lp, dp, dp, dp, dp, dp, dp, ctypes.c_double, ctypes.c_double, dp]
    fn.restype = lp
    _LOADED[key] = (lib, str(target))
    return _LOADED[key]
