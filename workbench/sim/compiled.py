"""The casadi paths: :func:`~workbench.sim.step.loop_step` traced once with
exact casadi operations into an SX function, then either

* compiled (:class:`CompiledRunner`): the trace generated as C with the chunk
  driver of :mod:`workbench.sim.codegen`, built by the system C compiler once per
  loop structure (cached on disk) and run over whole chunks of the horizon for
  the whole batch; or
* evaluated by casadi's virtual machine (:class:`CasadiRunner`): unrolled over an
  RST chunk for one scenario, mapped over the batch and rolled with ``mapaccum``
  for several (no C compiler needed).

Nothing here restates an equation: the only definition of the loop is
``loop_step``. The library runs casadi's own generated code of the trace, built
without fused multiply-add (:data:`workbench.sim.codegen.FLAGS`), so it gives the
virtual machine's numbers bit for bit. Against the numpy step both differ by rounding
(the traced graph groups some sums and products otherwise than numpy's matrix
products), which the loop amplifies to 1e-13 .. 1e-10 relative over a few seconds
(largest where the estimator is poorly excited; ``tests/test_compiled.py``).

casadi is imported inside the functions that build casadi objects: the numpy
runner of :mod:`workbench.sim.engine` imports this module but must run (and
import quickly) without casadi.
"""

from __future__ import annotations

import ctypes
import warnings

import numpy as np

from workbench.sim.codegen import library
from workbench.sim.ops import CasadiOps
from workbench.sim.step import EXO_NAMES, OUT_NAMES, loop_step

__all__ = ["CasadiRunner", "CompiledRunner", "symbolic_step", "pack_params", "pack_params_batch",
           "compiled_runner"]

def par_shapes(n_xp=3):
    """Shapes of the per-chunk parameters for a plant state of ``n_xp`` rows (3, or 3 plus
    the order of a truth plant's ``T(s)``, issue 14)."""
    return (("g1", (1, 1)), ("Ad", (n_xp, n_xp)), ("Bd", (n_xp, 1)), ("P1", (3, 3)), ("G1", (3, 1)), ("C1", (1, 3)),
            ("P2", (3, 3)), ("G2", (3, 1)), ("C2", (1, 3)), ("D2", (1, 1)), ("guard", (1, 1)),
            ("hold", (1, 1)), ("rob", (1, 1)))


PAR_SHAPES = par_shapes(3)     # the model plant's


def symbolic_step(L, ops=None):
    """casadi Function ``step(s, x, p) -> (s_next, out)`` of one loop step.

    ``s`` stacks the state rows in ``L.sizes`` order, ``x`` the exogenous
    rows :data:`EXO_NAMES`, ``p`` the per-chunk parameters (:data:`PAR_SHAPES`,
    each matrix column-major). ``ops`` defaults to exact casadi operations;
    pass ``CasadiOps(sharpness=k)`` for the smooth relaxation.
    """
    import casadi as ca

    ops = ops or CasadiOps()
    ns = sum(L.sizes.values())
    S = ca.SX.sym("s", ns)
    X = ca.SX.sym("x", len(EXO_NAMES))
    shapes = par_shapes(L.sizes["xp"])
    npar = sum(r * c for _, (r, c) in shapes)
    Pv = ca.SX.sym("p", npar)
    s, i = {}, 0
    for k, n in L.sizes.items():
        s[k] = S[i:i + n]
        i += n
    x = {k: X[j] for j, k in enumerate(EXO_NAMES)}
    P, i = {}, 0
    for k, (r, c) in shapes:
        P[k] = ca.reshape(Pv[i:i + r * c], r, c)
        i += r * c
    sn, out = loop_step(L, s, x, P, ops)
    Sn = ca.vertcat(*[sn[k] for k in L.sizes])
    O = ca.vertcat(*[out[k] for k in OUT_NAMES])
    return ca.Function("loop_step", [S, X, Pv], [Sn, O], ["s", "x", "p"], ["s_next", "out"])


def pack_params(P, b=0):
    """Per-chunk numpy parameters of scenario ``b`` as the flat vector ``p``."""
    parts = []
    for k, (r, c) in par_shapes(np.shape(P["Ad"])[-1]):
        a = np.asarray(P[k])
        if k in ("g1", "guard", "hold", "rob"):
            a = a[:, b].reshape(1, 1)
        elif a.ndim == 3:
            a = a[b]
        parts.append(np.asarray(a, float).reshape(r, c).ravel(order="F"))
    return np.concatenate(parts)


def pack_params_batch(P, B):
    """Every scenario's :func:`pack_params` at once: ``(B, n_p)``, C-contiguous."""
    parts = []
    for k, (r, c) in par_shapes(np.shape(P["Ad"])[-1]):
        a = np.asarray(P[k], float)
        if k in ("g1", "guard", "hold", "rob"):
            a = a.reshape(B, 1)
        else:
            a = np.broadcast_to(a, (B, r, c)) if a.ndim == 2 else a.reshape(B, r, c)
            a = a.transpose(0, 2, 1).reshape(B, r * c)        # column-major per scenario
        parts.append(a)
    return np.ascontiguousarray(np.concatenate(parts, axis=1))


class CompiledRunner:
    """Runs whole chunks of the horizon in the compiled library of the loop.

    :meth:`run_chunks` steps every scenario of the batch through chunk ``c`` and
    on through the following chunks with the same parameters while the engine
    would do nothing between them: it stops at the end of the horizon, after
    ``max_chunks``, before a chunk with a plant jump, and after a chunk at whose
    end a scenario's state is non-finite or beyond the divergence limit or its
    estimate has moved enough for the engine to re-solve its RST controller (the
    engine's own tests, evaluated the same way in C). The engine then does what
    it does at that boundary and calls again.
    """

    def __init__(self, L, lib):
        self.L = L
        self.lib = lib
        self.keys = list(L.sizes)
        self.fn = lib.wb_run

    def run_chunks(self, s, X, P, bounds, c, max_chunks, th_solved, jump, O):
        """Step chunks ``c, c+1, ...`` (at most ``max_chunks``); returns ``(s_next, chunks run)``.

        ``X`` (9, B, N) and ``O`` (19, B, N) (or None: not recorded) are C-contiguous and
        written in place; ``bounds`` int64, ``jump`` uint8 per chunk, ``th_solved`` (B, 3)."""
        L = self.L
        B = next(iter(s.values())).shape[1]
        S = np.ascontiguousarray(np.concatenate([s[k] for k in self.keys], axis=0).T)     # (B, ns)
        if P.get("_rows") is None:
            P["_rows"] = pack_params_batch(P, B)
        ths = np.ascontiguousarray(th_solved, dtype=float)
        ts = np.asarray(L.theta_s, float)
        ptr = lambda a: a.ctypes.data_as(ctypes.c_void_p)          # noqa: E731
        n = self.fn(B, X.shape[2], ptr(bounds), len(bounds) - 1, c, max_chunks, ptr(S), ptr(X), ptr(P["_rows"]),
                    None if O is None else ptr(O), ptr(ths), ptr(ts), float(L.settings.rst_rel_change),
                    float(L.settings.diverge_limit_m), ptr(jump))
        s_next, i = {}, 0
        for k in self.keys:
            m = L.sizes[k]
            s_next[k] = np.ascontiguousarray(S[:, i:i + m].T)
            i += m
        return s_next, int(n)


def compiled_runner(L):
    """A :class:`CompiledRunner` for loop ``L``, or None after a one-line warning (no C
    compiler, or it failed): the caller then runs casadi's virtual machine."""
    lib, where = library(symbolic_step(L), L)
    if lib is None:
        warnings.warn(f"compiled simulator unavailable ({where}); using casadi's virtual machine", RuntimeWarning,
                      stacklevel=3)
        return None
    return CompiledRunner(L, lib)


class CasadiRunner:
    """Evaluates chunks of steps with the generated function.

    One scenario: the step is unrolled symbolically over the chunk (an SX
    function of ``n`` steps, evaluated by casadi's virtual machine; no C
    compiler needed). Several scenarios: the step is mapped over the batch
    (``Function.map``, optionally JIT-compiled with the system C compiler,
    ``jit=True``) and rolled over the chunk with ``mapaccum``.
    """

    def __init__(self, L, jit=False):
        import casadi as ca

        self.ca = ca
        self.L = L
        self.F = symbolic_step(L)
        if jit:
            self.F = ca.Function("loop_step_jit", self.F.sx_in(), self.F(*self.F.sx_in()),
                                 {"jit": True, "compiler": "shell", "jit_options": {"flags": ["-O2"]}})
        self._fn = {}

    def _chunk_fn(self, n, B):
        key = (n, B)
        if key not in self._fn:
            ca, F = self.ca, self.F
            if B == 1 and not F.has_free() and F.is_a("SXFunction"):
                S = ca.SX.sym("s", F.size1_in(0))
                X = ca.SX.sym("x", F.size1_in(1), n)
                P = ca.SX.sym("p", F.size1_in(2))
                s, outs = S, []
                for k in range(n):
                    s, o = F(s, X[:, k], P)
                    outs.append(o)
                self._fn[key] = ("unrolled", ca.Function("chunk", [S, X, P], [s, ca.horzcat(*outs)]))
            else:
                self._fn[key] = ("mapped", F.map(B).mapaccum("chunk", n))
        return self._fn[key]

    def run_chunk(self, s, X, P):
        L = self.L
        keys = list(L.sizes)
        Bn = next(iter(s.values())).shape[1]
        n = X.shape[2] if isinstance(X, np.ndarray) else next(iter(X.values())).shape[1]
        kind, fn = self._chunk_fn(n, Bn)
        S0 = np.concatenate([s[k] for k in keys], axis=0)                 # (ns, B)
        Xs = X if isinstance(X, np.ndarray) else np.stack([X[k] for k in EXO_NAMES])   # (9, B, n)
        if P.get("_packed") is None:
            P["_packed"] = np.stack([pack_params(P, b) for b in range(Bn)], axis=1)   # (np, B)
        p = P["_packed"]
        outs = {}
        if kind == "unrolled":
            Sn, O = fn(S0[:, 0], Xs[:, 0, :], p[:, 0])
            Sn = np.asarray(Sn).reshape(-1, 1)
            O = np.asarray(O)[:, None, :]                                  # (no, 1, n)
        else:
            Xm = Xs.transpose(0, 2, 1).reshape(Xs.shape[0], n * Bn)        # step-major blocks of B
            Sall, O = fn(S0, Xm, np.tile(p, (1, n)))
            Sn = np.asarray(Sall)[:, -Bn:]
            O = np.asarray(O).reshape(len(OUT_NAMES), n, Bn).transpose(0, 2, 1)
        s_next, i = {}, 0
        for k in keys:
            m = L.sizes[k]
            s_next[k] = Sn[i:i + m].copy()
            i += m
        for j, k in enumerate(OUT_NAMES):
            outs[k] = O[j]
        return s_next, outs
