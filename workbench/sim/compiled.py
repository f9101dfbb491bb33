"""The casadi paths: :func:`~workbench.sim.step.loop_step` traced once with
exact casadi operations into an SX function, then either

* compiled (:class:`CompiledRunner`): the trace generated as C with the chunk
  driver of :mod:`workbench.sim.codegen`, built by the system C compiler once per
  loop structure (cached on disk) and run over whole chunks of the horizon for
  the whole batch; or
* evaluated by casadi's virtual machine (:class:`CasadiRunner`): unrolled over an
  RST chunk for one scenario, mapped over the batch and rolled with ``mapaccum``
  for several (no C compiler needed).

The library's step is :func:`split_step`'s: the same trace with its deferred block (the box
projection, :meth:`~workbench.sim.ops.NumpyOps.deferred`) as a function of its own, which the
library evaluates only where it is needed (:mod:`workbench.sim.codegen`).

Nothing here restates an equation: the only definition of the loop is
``loop_step``, and of the RST re-solve :mod:`workbench.sim.rst` (the library re-solves
in casadi's C of its trace, :func:`~workbench.sim.rst.resolve_function`; the numpy and
VM runners re-solve with its numpy evaluation). The library runs casadi's own generated
code of the step trace, built without fused multiply-add
(:data:`workbench.sim.codegen.FLAGS`). Against the numpy step it differs by rounding (the
traced graph groups some sums and products otherwise than numpy's matrix products), which
the loop amplifies to 1e-13 .. 1e-10 relative over a few seconds (largest where the
estimator is poorly excited); the stated tolerance of the two evaluations of the one
definition is 1e-9 relative on every recorded signal with identical switch times
(``tests/sim/test_compiled.py``).

casadi is imported inside the functions that build casadi objects: the numpy
runner of :mod:`workbench.sim.engine` imports this module but must run (and
import quickly) without casadi.
"""

from __future__ import annotations

import contextlib
import ctypes
import warnings
from dataclasses import dataclass, field

import numpy as np

from workbench.sim.codegen import ROB_CALLBACK, build_lock, library, library_by_fingerprint, remember_fingerprint
from workbench.sim.fingerprint import loop_fingerprint
from workbench.sim.ops import CasadiOps, exact_trace
from workbench.sim.step import EXO_NAMES, OUT_NAMES, loop_step

__all__ = ["CasadiRunner", "CompiledRunner", "LibraryState", "ChunkOptions", "symbolic_step", "split_step", "SplitStep", "pack_params", "pack_params_batch",
           "unpack_params_batch", "param_offsets", "compiled_runner", "par_shapes", "loop_par_shapes", "unavailable"]

def par_shapes(n_xp=3, n_R=3, model=False):
    """Shapes of the per-chunk parameters for a plant state of ``n_xp`` rows (the plant's
    order, plus that of a truth plant's ``T(s)``) and RST halves of order ``n_R``.
    ``P1 .. D2`` are consecutive (the compiled re-solve writes them as one block). A
    ``[plant.model]`` plant (``model``) adds, after them, its disturbance input column ``Ew`` and
    its output rows ``Cy``, ``Dy`` (``x_r``, ``x_r''``; they change with its parameters)."""
    base = (("g1", (1, 1)), ("Ad", (n_xp, n_xp)), ("Bd", (n_xp, 1)), ("P1", (n_R, n_R)), ("G1", (n_R, 1)),
            ("C1", (1, n_R)), ("P2", (n_R, n_R)), ("G2", (n_R, 1)), ("C2", (1, n_R)), ("D2", (1, 1)),
            ("guard", (1, 1)), ("hold", (1, 1)), ("rob", (1, 1)), ("pay", (1, 1)), ("m2", (1, 1)), ("qh", (1, 1)))
    return base + ((("Ew", (n_xp, 1)), ("Cy", (2, n_xp)), ("Dy", (2, 2))) if model else ())


def loop_par_shapes(L):
    """:func:`par_shapes` of a :class:`~workbench.sim.step.Loop`."""
    return par_shapes(L.sizes["xp"], L.sizes["xC1"], L.model_plant)


SCALAR_PARAMS = ("g1", "guard", "hold", "rob", "pay", "m2", "qh")   # one number per scenario


PAR_SHAPES = par_shapes(3)     # the paper's plant


def _shapes_of(P):
    """:func:`par_shapes` of a parameter dict (its plant and RST orders)."""
    return par_shapes(np.shape(P["Ad"])[-1], np.shape(P["P1"])[-1], "Cy" in P)


def param_offsets(n_xp=3, n_R=3, model=False):
    """``({name: offset}, length)`` of the packed parameter row (:func:`pack_params`)."""
    off, i = {}, 0
    for k, (r, c) in par_shapes(n_xp, n_R, model):
        off[k] = i
        i += r * c
    return off, i


def symbolic_step(L, ops=None):
    """casadi Function ``step(s, x, p) -> (s_next, out)`` of one loop step.

    ``s`` stacks the state rows in ``L.sizes`` order, ``x`` the exogenous
    rows :data:`EXO_NAMES`, ``p`` the per-chunk parameters (:data:`PAR_SHAPES`,
    each matrix column-major). ``ops`` defaults to exact casadi operations;
    pass ``CasadiOps(sharpness=k)`` for the smooth relaxation.
    """
    if ops is None:                  # the exact step: traced operation by operation as numpy runs it
        with exact_trace():
            return _traced_step(L, CasadiOps())
    return _traced_step(L, ops)


def _traced_step(L, ops):
    """:func:`symbolic_step`'s trace with operations ``ops`` (one trace per call of it)."""
    import casadi as ca

    S, X, Pv, Sn, O = _trace_symbols(L, ops)
    return ca.Function("loop_step", [S, X, Pv], [Sn, O], ["s", "x", "p"], ["s_next", "out"])


def _trace_symbols(L, ops):
    """``loop_step`` of loop ``L`` on casadi symbols with operations ``ops``: the stacked state,
    exogenous and parameter symbols and the stacked next state and outputs."""
    import casadi as ca

    ns = sum(L.sizes.values())
    S = ca.SX.sym("s", ns)
    X = ca.SX.sym("x", len(EXO_NAMES))
    shapes = loop_par_shapes(L)
    Pv = ca.SX.sym("p", sum(r * c for _, (r, c) in shapes))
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
    return S, X, Pv, Sn, O


class _DeferringOps(CasadiOps):
    """Exact casadi operations that leave :meth:`~workbench.sim.ops.NumpyOps.deferred` blocks out
    of the trace: each becomes a fresh symbol, its arguments and indicator recorded."""

    def __init__(self):
        super().__init__()
        self.blocks = []

    def deferred(self, fn, x, args, unchanged):
        ca = self.ca
        y = ca.SX.sym(f"deferred{len(self.blocks)}", x.shape[0])
        self.blocks.append((y, fn, x, args, unchanged(x, *args, self)))
        return y


@dataclass(frozen=True)
class SplitStep:
    """The step traced with its deferred block (:meth:`~workbench.sim.ops.NumpyOps.deferred`) apart.

    Attributes
    ----------
    main : casadi Function
        ``(s, x, p) -> (s_next, out, block_in, same)``: the step with the block's value replaced by
        its argument ``x`` (rows ``slots`` of ``s_next``), the block's inputs, and its indicator
        ``same`` (1: the block's value is ``x``).
    block : casadi Function or None
        ``block_in -> value`` (None: the step has no deferred block; ``main`` is then the whole
        step, with its two outputs).
    slots : tuple
        The rows of ``s_next`` the block's value goes to.

    Notes
    -----
    Where ``same`` is 1 the block's value is ``x + 0`` (the step's ``where`` is
    ``if_else_zero(c, a) + if_else_zero(!c, b)`` in casadi's C: a -0 comes out +0), so the library
    writes ``x + 0.0`` there and evaluates ``block`` for the other scenarios (the lanes of a group
    together): the same numbers as the whole trace.
    """

    main: object
    block: object
    slots: tuple


def split_step(L):
    """:class:`SplitStep` of loop ``L``: :func:`symbolic_step` with its deferred block (the box
    projection) as a function of its own; the whole step in ``main`` when the block's value feeds
    anything but the next state's rows it is assigned to. Traced without casadi's simplifications
    (:func:`~workbench.sim.ops.exact_trace`)."""
    with exact_trace():
        return _split_step(L)


def _split_step(L):
    import casadi as ca

    ops = _DeferringOps()
    ns = sum(L.sizes.values())
    S, X, Pv, Sn, O = _trace_symbols(L, ops)
    if len(ops.blocks) != 1:
        return SplitStep(symbolic_step(L), None, ())
    y, fn, xb, args, same = ops.blocks[0]
    # the block's value must reach the next state only, each entry of it one row as it is
    rows = [j for j in range(ns) if ca.depends_on(Sn[j], y)]
    if ca.depends_on(O, y) or len(rows) != y.shape[0] or any(
            not ca.is_equal(Sn[j], y[q]) for q, j in enumerate(rows)):
        return SplitStep(symbolic_step(L), None, ())
    sx_args = [a for a in args if isinstance(a, ca.SX)]
    block_in = ca.vertcat(xb, *[ca.vec(a) for a in sx_args])
    main = ca.Function("loop_step", [S, X, Pv], [ca.substitute(Sn, y, xb), O, block_in, same],
                       ["s", "x", "p"], ["s_next", "out", "block_in", "same"])
    # the block on symbols of its inputs: the same operations on the same kinds of operand
    Bi = ca.SX.sym("block_in", block_in.shape[0])
    j, xs = xb.shape[0], Bi[:xb.shape[0]]
    fargs = []
    for a in args:
        if isinstance(a, ca.SX):
            fargs.append(ca.reshape(Bi[j:j + a.numel()], a.shape[0], a.shape[1]))
            j += a.numel()
        else:
            fargs.append(a)
    block = ca.Function("wb_block", [Bi], [fn(xs, *fargs, CasadiOps())], ["block_in"], ["value"])
    return SplitStep(main, block, tuple(rows))


def pack_params(P, b=0):
    """Per-chunk numpy parameters of scenario ``b`` as the flat vector ``p``."""
    parts = []
    for k, (r, c) in _shapes_of(P):
        a = np.asarray(P[k])
        if k in SCALAR_PARAMS:
            a = a[:, b].reshape(1, 1)
        elif a.ndim == 3:
            a = a[b]
        parts.append(np.asarray(a, float).reshape(r, c).ravel(order="F"))
    return np.concatenate(parts)


def pack_params_batch(P, B):
    """Every scenario's :func:`pack_params` at once: ``(B, n_p)``, C-contiguous."""
    parts = []
    for k, (r, c) in _shapes_of(P):
        a = np.asarray(P[k], float)
        if k in SCALAR_PARAMS:
            a = a.reshape(B, 1)
        else:
            a = np.broadcast_to(a, (B, r, c)) if a.ndim == 2 else a.reshape(B, r, c)
            a = a.transpose(0, 2, 1).reshape(B, r * c)        # column-major per scenario
        parts.append(a)
    return np.ascontiguousarray(np.concatenate(parts, axis=1))


def unpack_params_batch(rows, n_xp, n_R=3, model=False):
    """The inverse of :func:`pack_params_batch`: the per-chunk parameter dict (the layout of
    :meth:`~workbench.sim.step.Loop.params`) of packed rows ``(B, n_p)``."""
    rows = np.asarray(rows, float)
    B = rows.shape[0]
    P, i = {}, 0
    for k, (r, c) in par_shapes(n_xp, n_R, model):
        a = rows[:, i:i + r * c]
        i += r * c
        P[k] = a.reshape(1, B).copy() if k in SCALAR_PARAMS else \
            np.ascontiguousarray(a.reshape(B, c, r).transpose(0, 2, 1))
    return P


@dataclass
class LibraryState:
    """The arrays :meth:`CompiledRunner.run_chunks` advances in place (C-contiguous float).

    Attributes
    ----------
    rows : (B, n_p)
        Each scenario's packed per-chunk parameters (:func:`pack_params_batch`): a re-solve
        writes its RST fields, a boundary its guard and hold flags.
    th_solved : (B, n_theta)
        The estimates each scenario's RST was last re-solved at (the trigger's reference).
    theta_rst : (B, n_theta) or None
        The estimates its RST in use was solved at (guarded rows keep theirs); read whenever a
        log is kept, written by the library's re-solves.
    rst : (B, n_R + n_S + n_T) or None
        The RST coefficients ``[R | S | T]``; with it the library re-solves, without it it
        stops at the first boundary where a scenario would re-solve.
    rst_orders : tuple
        The column counts of ``R``, ``S``, ``T`` in ``rst``.
    """

    rows: np.ndarray
    th_solved: np.ndarray
    theta_rst: np.ndarray | None = None
    rst: np.ndarray | None = None
    rst_orders: tuple = (0, 0, 0)

    def __post_init__(self):
        for name in ("rows", "th_solved", "theta_rst", "rst"):
            a = getattr(self, name)
            if a is not None and not (isinstance(a, np.ndarray) and a.dtype == float and a.flags.c_contiguous
                                      and a.flags.writeable):
                raise ValueError(f"LibraryState.{name} must be a writeable C-contiguous float array "
                                 "(the library updates it in place)")

    @classmethod
    def of(cls, rows, th_solved, theta_rst=None, cur=None):
        """The state with ``cur`` (``[R, S, T]``, or None: no re-solves in the library)."""
        rst = None if cur is None else np.ascontiguousarray(np.concatenate(cur, axis=1), dtype=float)
        return cls(rows, th_solved, theta_rst, rst, tuple(a.shape[1] for a in cur) if cur is not None else (0, 0, 0))


@dataclass(frozen=True)
class ChunkOptions:
    """What stays fixed over a run of :meth:`CompiledRunner.run_chunks`.

    Attributes
    ----------
    X : (9, B) uintp
        The address of each exogenous signal of each scenario (C-contiguous float arrays of
        ``N`` steps, :data:`~workbench.sim.step.EXO_NAMES` order).
    N : int
        Steps of the horizon.
    bounds : (n_chunks + 1,) int64
        Chunk boundaries (:func:`~workbench.sim.schedule.chunk_bounds`).
    jump : (n_chunks + 1,) uint8
        1 where a chunk begins with a plant jump (the library stops before it).
    O : (n_out, B, N) or None
        The recorded outputs, written in place (None: nothing recorded).
    o_rows : (19,) int64
        The row of ``O`` each output of :data:`~workbench.sim.step.OUT_NAMES` goes to (-1: not
        recorded).
    log : (n_chunks, B, n_p + n_theta) or None
        Receives each chunk's parameter rows and ``theta_rst`` as it starts.
    """

    X: np.ndarray
    N: int
    bounds: np.ndarray
    jump: np.ndarray
    O: np.ndarray | None = None
    o_rows: np.ndarray = field(default_factory=lambda: np.arange(len(OUT_NAMES), dtype=np.int64))
    log: np.ndarray | None = None


# wb_run's error statuses (codegen.DRIVER)
_STATUS = {-1: "an index out of range", -2: "a buffer it needs is NULL", -3: "out of memory"}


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
        self.npar = param_offsets(L.sizes["xp"], L.sizes["xC1"], L.model_plant)[1]
        # the RST re-solves run in the library (its C of the traced workbench.sim.rst), [mrac]
        # rst_max_step's hold included, unless a per-chunk option needs the engine at every
        # re-solve ([supervisor] robust_check: rst_robust; engage_check: sim/engage.py)
        self.resolve = not L.rob_needed and L.engage is None
        # ... and where the engine asks for it, run by run (the re-solves an engine's option
        # needs at none of the boundaries of that run: sim/engine.py); never with robust_check,
        # which reads the robust check at every step
        self.may_resolve = not L.robust_check
        self.max_step = float(L.rst_max_step or 0.0)
        self.n_theta = L.sizes["th"]
        off = param_offsets(L.sizes["xp"], L.sizes["xC1"], L.model_plant)[0]
        self.hold_column, self.guard_column = off["hold"], off["guard"]

    def rst_columns(self):
        """The columns of a packed parameter row that the RST re-solve writes (g1, P1 .. D2)."""
        off, _ = param_offsets(self.L.sizes["xp"], self.L.sizes["xC1"], self.L.model_plant)
        nR = self.L.sizes["xC1"]
        return np.r_[off["g1"], off["P1"]:off["D2"] + 1] if nR else np.array([off["g1"]])

    def resolve_rows(self, theta, cur):
        """The library's re-solve of rows ``theta`` (k, n_theta): ``(R, S, T, ok, rows)`` with
        ``R, S, T`` shaped like the engine's ``cur`` (NaN where the guard trips) and ``rows``
        (k, n_p) the packed parameter rows whose RST fields (:meth:`rst_columns`) it wrote."""
        th = np.ascontiguousarray(theta, dtype=float)
        k = th.shape[0]
        nR, nS, nT = (a.shape[1] for a in cur)
        rst = np.full((k, nR + nS + nT), np.nan)
        rows = np.zeros((k, self.npar))
        verdict = np.zeros(k, np.int64)
        ptr = lambda a: a.ctypes.data_as(ctypes.c_void_p)          # noqa: E731
        self.lib.wb_resolve_rows(k, ptr(th), ptr(rst), ptr(rows), ptr(verdict))
        ok = verdict == 1
        rst[~ok] = np.nan
        return rst[:, :nR], rst[:, nR:nR + nS], rst[:, nR + nS:], ok, rows

    def run_chunks(self, s, c, max_chunks, state, opts, guard_thr=0.0, rob=None):
        """Step chunks ``c, c+1, ...`` (at most ``max_chunks``) of the batch in state ``s``; returns
        ``(s_next, chunks run, cur)``.

        ``state`` (:class:`LibraryState`): the arrays the library advances in place (the packed
        parameter rows, the estimates the RST controllers were solved at); ``opts``
        (:class:`ChunkOptions`): what stays fixed over a run (signals, boundaries, jumps, output
        buffers). With ``state.rst`` (the RST coefficients) the library re-solves and holds at the
        boundaries where the engine would (:class:`~workbench.sim.schedule.Schedule`, same numbers);
        ``cur`` is then the new ``[R, S, T]`` when it re-solved any row, else None. ``guard_thr`` > 0
        (with re-solves): the library stops instead at a re-solve of a row whose guard could engage
        before the run ends (time degraded ``g_h + (steps left + 1) h > guard_thr``): the engine
        evaluates the robust check that guard reads (:func:`workbench.sim.engine._fresh_rob`).
        ``rob`` = ``(check, out, stale)`` with ``guard_thr``: instead of stopping there the library
        calls ``check(theta, R, S, T)`` (a row's estimate and RST; True where robustly stable) at
        the boundary before the first chunk whose steps its guard could read it in, for each row
        whose RST has no check yet (``stale`` (B,) float, 1.0 there: re-solved, by the engine or
        the library; updated in place), writes the verdict into the row's parameters and runs on;
        ``out`` (B,) float: the verdicts asked for in the run (NaN where none was, or the row was
        re-solved after it)."""
        L = self.L
        B = next(iter(s.values())).shape[1]
        S = np.ascontiguousarray(np.concatenate([s[k] for k in self.keys], axis=0).T)     # (B, ns)
        resolve = self.may_resolve and state.rst is not None
        if opts.log is not None and state.theta_rst is None:
            raise ValueError("log needs theta_rst (each logged chunk records the estimates its RST was solved at)")
        ts = np.asarray(L.theta_s, float)
        nres = ctypes.c_long(0)
        O, N = opts.O, opts.N
        self._check_buffers(B, N, S, opts.X, state.rows, O, state.th_solved, opts.bounds, opts.jump,
                            state.rst if resolve else None, state.theta_rst, opts.log, opts.o_rows)
        ptr = lambda a: None if a is None else a.ctypes.data_as(ctypes.c_void_p)          # noqa: E731
        errors = []
        callback, rob_out, stale = ROB_CALLBACK(), None, None      # a NULL pointer: the library stops instead
        if rob is not None and resolve and guard_thr > 0:
            check, rob_out, stale = rob
            for name, a in (("out", rob_out), ("stale", stale)):
                if a.shape != (B,) or a.dtype != float or not a.flags.c_contiguous:
                    raise ValueError(f"compiled runner: the robust check's {name} must be a C-contiguous float "
                                     f"array of shape ({B},), got {a.dtype.name} {a.shape}")
            nR, nS, _ = state.rst_orders
            nth, nrst = state.th_solved.shape[1], state.rst.shape[1]

            def verdict(b, th_p, rst_p):
                try:
                    th = np.ctypeslib.as_array(th_p, (nth,)).copy()
                    r = np.ctypeslib.as_array(rst_p, (nrst,)).copy()
                    return 1.0 if check(th, r[:nR], r[nR:nR + nS], r[nR + nS:]) else 0.0
                except BaseException as exc:        # raised below: a C caller cannot propagate it
                    errors.append(exc)
                    return 0.0

            callback = ROB_CALLBACK(verdict)
        n = self.fn(B, N, ptr(opts.bounds), len(opts.bounds) - 1, c, max_chunks, ptr(S), ptr(opts.X),
                    ptr(state.rows), ptr(O), ptr(state.th_solved), ptr(ts), float(L.settings.rst_rel_change),
                    float(L.settings.diverge_limit_m), ptr(opts.jump), int(resolve), ptr(state.rst if resolve else None),
                    ptr(state.theta_rst), ptr(opts.log), ctypes.byref(nres), ptr(opts.o_rows),
                    0 if O is None else O.shape[0], self.max_step if resolve else 0.0,
                    float(guard_thr) if resolve else 0.0, float(L.h), callback, ptr(rob_out), ptr(stale))
        if errors:
            raise errors[0]
        if n < 0:
            raise RuntimeError(f"compiled simulator library refused the call (status {n}: "
                               f"{_STATUS.get(n, 'unknown')}; chunk {c} of {len(opts.bounds) - 1}, batch of {B}, "
                               f"{N} steps); nothing was stepped")
        s_next, i = {}, 0
        for k in self.keys:
            m = L.sizes[k]
            s_next[k] = np.ascontiguousarray(S[:, i:i + m].T)
            i += m
        cur = None
        if nres.value:
            nR, nS, _ = state.rst_orders
            r = state.rst
            cur = [r[:, :nR].copy(), r[:, nR:nR + nS].copy(), r[:, nR + nS:].copy()]
        return s_next, int(n), cur

    def _check_buffers(self, B, N, S, X, rows, O, ths, bounds, jump, rst, theta_rst, log, o_rows):
        """Every buffer the library indexes has the shape and layout it indexes it with (the C
        driver checks the indices it is given, not the lengths of the arrays behind them)."""
        sz = (ctypes.c_long * 6)()
        self.lib.wb_sizes(sz)
        ns, nx, npar, no, nrst, nth = list(sz)
        nc = len(bounds) - 1
        want = [("S", S, (B, ns), float), ("X", X, (nx, B), np.uintp), ("P rows", rows, (B, npar), float),
                ("th_solved", ths, (B, nth), float), ("bounds", bounds, (nc + 1,), np.int64),
                ("o_rows", o_rows, (no,), np.int64)]
        if O is not None:
            want.append(("O", O, (O.shape[0], B, N), float))
        if rst is not None:
            want.append(("RST coefficients", rst, (B, nrst), float))
        if theta_rst is not None:
            want.append(("theta_rst", theta_rst, (B, nth), float))
        if log is not None:
            want.append(("log", log, (nc, B, npar + nth), float))
        for name, a, shape, dt in want:
            if a.shape != shape or a.dtype != dt or not a.flags.c_contiguous:
                raise ValueError(f"compiled runner: {name} must be a C-contiguous {np.dtype(dt).name} array of "
                                 f"shape {shape}, got {a.dtype.name} {a.shape}")
        if jump.dtype != np.uint8 or jump.ndim != 1 or jump.shape[0] < nc + 1 or not jump.flags.c_contiguous:
            raise ValueError(f"compiled runner: jump must be a C-contiguous uint8 array of at least {nc + 1} "
                             f"entries, got {jump.dtype.name} {jump.shape}")
        if int(bounds[-1]) > N or (O is not None and np.any(o_rows >= O.shape[0])):
            raise ValueError(f"compiled runner: bounds end at {int(bounds[-1])} > N = {N}, or an output row "
                             "is beyond O")

    def schedule_from_log(self, log, n_chunks):
        """``(params, theta_rst, guard)`` lists of the first ``n_chunks`` chunks of a run's ``log``
        (the dicts of :func:`unpack_params_batch`, views of one unpacking of the whole log)."""
        n, B = n_chunks, log.shape[1]
        allp = unpack_params_batch(log[:n, :, :self.npar].reshape(n * B, self.npar), self.L.sizes["xp"],
                                   self.L.sizes["xC1"], self.L.model_plant)
        params = []
        for c in range(n):
            sl = slice(c * B, (c + 1) * B)
            params.append({k: (v[:, sl] if v.ndim == 2 else v[sl]) for k, v in allp.items()})
        thr = log[:n, :, self.npar:]
        return params, list(thr), [p["guard"][0] > 0.5 for p in params]


def compiled_runner(L):
    """A :class:`CompiledRunner` for loop ``L``, or None after a one-line warning (no C
    compiler, or it failed): the caller then runs casadi's virtual machine."""
    # a loop seen before (same state, same code) finds its library without the trace and the C
    # generation (workbench.sim.fingerprint); otherwise trace, build or find by source, remember
    fp = loop_fingerprint(L)
    hit = library_by_fingerprint(fp) if fp else None
    if hit is not None:
        return CompiledRunner(L, hit[0])
    # one builder per loop at a time (another process may be tracing the same one): look again
    # once the lock is held
    with build_lock(fp) if fp else contextlib.nullcontext():
        hit = library_by_fingerprint(fp) if fp else None
        if hit is not None:
            return CompiledRunner(L, hit[0])
        lib, where = library(split_step(L), L,
                             param_offsets(L.sizes["xp"], L.sizes["xC1"], L.model_plant)[0])
        if lib is not None and fp:
            remember_fingerprint(fp, where)
    if lib is None:
        unavailable(f"compiled simulator unavailable ({where}); using casadi's virtual machine")
        return None
    return CompiledRunner(L, lib)


_NOTICED: set = set()


def unavailable(message):
    """Say once per process (per reason) why a faster simulator path is not used: a
    RuntimeWarning, on every platform; the run goes on with the slower path it names."""
    if message not in _NOTICED:
        _NOTICED.add(message)
        warnings.warn(message, RuntimeWarning, stacklevel=3)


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

    def run_chunk(self, s, X, p):
        """Step the chunk of exogenous samples ``X`` (9, B, n) from state ``s`` with the packed
        parameters ``p`` (n_p, B: :func:`pack_params` of each scenario); returns ``(s_next,
        {output: (B, n)})``."""
        L = self.L
        keys = list(L.sizes)
        Bn = next(iter(s.values())).shape[1]
        n = X.shape[2] if isinstance(X, np.ndarray) else next(iter(X.values())).shape[1]
        kind, fn = self._chunk_fn(n, Bn)
        S0 = np.concatenate([s[k] for k in keys], axis=0)                 # (ns, B)
        Xs = X if isinstance(X, np.ndarray) else np.stack([X[k] for k in EXO_NAMES])   # (9, B, n)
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
