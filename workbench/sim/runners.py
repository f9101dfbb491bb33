"""The three ways of stepping a batch's chunks, behind one interface (:class:`Runner`).

:func:`workbench.sim.engine.run_batch` decides at the chunk boundaries (plant jumps, RST
re-solves and holds, divergence: :class:`~workbench.sim.schedule.Schedule`) and asks a runner
to step the chunks between them:

* :class:`NumpyRunner`: :func:`~workbench.sim.step.loop_step` with numpy operations, batched
  over scenarios, step by step (the reference);
* :class:`VmRunner`: the same step traced and evaluated by casadi's virtual machine
  (:class:`~workbench.sim.compiled.CasadiRunner`), chunk by chunk;
* :class:`LibraryRunner`: the trace as C (:class:`~workbench.sim.compiled.CompiledRunner`),
  which runs on through the boundaries at which nothing happens and there re-solves (and
  holds) the RST controllers itself, by the same rule and the same numbers
  (casadi's C of :mod:`workbench.sim.rst`).

Every runner keeps the outputs it records (:attr:`Runner.outputs`) and the parameters it was
last given (:meth:`Runner.load`); the engine's RST bookkeeping is :class:`RstState`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from workbench.sim.compiled import (CasadiRunner, ChunkOptions, LibraryState, pack_params, pack_params_batch,
                                    param_offsets)
from workbench.sim.mrac import rst_solve
from workbench.sim.ops import NUMPY
from workbench.sim.step import EXO_NAMES, OUT_NAMES, loop_step

__all__ = ["Runner", "RstState", "ChunkRun", "NumpyRunner", "VmRunner", "LibraryRunner"]


@dataclass
class RstState:
    """The RST controllers of a batch as the engine tracks them.

    Attributes
    ----------
    cur : list of (B, ·)
        ``[R, S, T]``, the coefficients in use (guarded rows keep their last good ones).
    blocks : tuple
        Their ZOH realizations (:func:`~workbench.sim.mrac.rst_blocks`), the step's parameters.
    ok : (B,) bool
        The Diophantine guard of each row's last solve (False: forced H-infinity).
    theta_rst : (B, n_theta)
        The estimates the RST in use was solved at.
    th_solved : (B, n_theta)
        The estimates of each row's last re-solve (the trigger's reference; a guarded solve
        updates it too).
    rob : (B,) bool
        ``[supervisor] robust_check``: each row's RST robustly stable over the plant box.
    """

    cur: list
    blocks: tuple
    ok: np.ndarray
    theta_rst: np.ndarray
    th_solved: np.ndarray
    rob: np.ndarray


@dataclass(frozen=True)
class ChunkRun:
    """What :meth:`Runner.run` did.

    Attributes
    ----------
    state : dict
        The state rows after the last step run.
    n_chunks : int
        Chunks run (1 for the numpy and VM runners).
    guard : (B,) bool or None
        The guard verdicts after the runner's own re-solves (None: it re-solved nothing).
    hold : (B,) bool or None
        The hold flags the runner left for the chunk after the ones it ran (None: it does not
        decide them).
    """

    state: dict
    n_chunks: int
    guard: np.ndarray | None = None
    hold: np.ndarray | None = None


class Runner(Protocol):
    """One interface for stepping a batch's chunks (module docstring)."""

    #: True when :meth:`run` re-solves and holds at the boundaries it runs through
    resolves_itself: bool
    #: True when the step's RST parameters come from :attr:`RstState.blocks` (else the runner's own)
    needs_blocks: bool
    #: ``{name: (B, N)}`` of the recorded outputs, or None
    outputs: dict | None

    def resolve(self, rows, theta, rst: RstState):
        """``(R, S, T, ok)`` of the RST re-solve of ``rows`` at estimates ``theta``."""

    def load(self, P: dict) -> None:
        """The per-chunk parameters (:meth:`~workbench.sim.step.Loop.params`) from now on."""

    def run(self, s: dict, c: int, max_chunks: int, rst: RstState) -> ChunkRun:
        """Step chunk ``c`` (and, if the runner can, on through at most ``max_chunks``)."""

    def schedule(self, n_chunks: int):
        """``(params, theta_rst, guard)`` of the first ``n_chunks`` chunks from the runner's own
        log, or None when it keeps none (the engine records them)."""


def _outputs(rec_names, B, N):
    return {k: np.zeros((B, N)) for k in rec_names} if rec_names else None


class NumpyRunner:
    """The numpy reference: one :func:`loop_step` per step, batched over the scenarios."""

    resolves_itself = False
    needs_blocks = True

    def __init__(self, L, ex, rec_names, sched):
        self.L, self.sched, self.rec = L, sched, tuple(rec_names)
        B, N = len(ex), int(sched.bounds[-1])
        self.X = {k: np.array([e[k] for e in ex], float) for k in EXO_NAMES}     # {name: (B, N)}
        self.outputs = _outputs(self.rec, B, N)
        self.P = None

    def resolve(self, rows, theta, rst):
        return rst_solve(theta, self.L.design, self.L.h)

    def load(self, P):
        self.P = P

    def run(self, s, c, max_chunks, rst):
        k0, k1 = self.sched.steps(c)
        for k in range(k0, k1):
            xk = {n: self.X[n][:, k][None, :] for n in self.X}
            s, o = loop_step(self.L, s, xk, self.P, NUMPY)
            if self.outputs is not None:
                for n in self.rec:
                    self.outputs[n][:, k] = o[n][0]
        return ChunkRun(s, 1)

    def schedule(self, n_chunks):
        return None


class VmRunner(NumpyRunner):
    """casadi's virtual machine: the traced step over a chunk (unrolled for one scenario,
    mapped and rolled with ``mapaccum`` for several; ``jit`` compiles the mapped step)."""

    def __init__(self, L, ex, rec_names, sched, jit=False):
        super().__init__(L, ex, rec_names, sched)
        B = len(ex)
        self.Xarr = np.stack([self.X[k] for k in EXO_NAMES])                       # (9, B, N)
        self.vm = CasadiRunner(L, jit=(B > 1 and jit))
        self.p = None

    def load(self, P):
        self.P = P
        self.p = np.stack([pack_params(P, b) for b in range(self.Xarr.shape[1])], axis=1)    # (n_p, B)

    def run(self, s, c, max_chunks, rst):
        k0, k1 = self.sched.steps(c)
        s, o = self.vm.run_chunk(s, self.Xarr[:, :, k0:k1], self.p)
        if self.outputs is not None:
            for k in self.rec:
                self.outputs[k][:, k0:k1] = o[k]
        return ChunkRun(s, 1)


class LibraryRunner:
    """The compiled library (:class:`~workbench.sim.compiled.CompiledRunner`) over whole runs of
    chunks; it re-solves in the library unless a per-chunk option needs the engine at every
    re-solve (``compiled.resolve`` False: then it stops at each boundary that re-solves, and the
    engine's re-solve there is the library's too, :meth:`resolve`)."""

    needs_blocks = False

    def __init__(self, compiled, ex, rec_names, sched, log=False):
        self.lib, self.sched, self.rec = compiled, sched, tuple(rec_names)
        L = compiled.L
        B, N = len(ex), int(sched.bounds[-1])
        self.B = B
        self.resolves_itself = bool(compiled.resolve)
        # the library reads each scenario's signals where they are (no (9, B, N) copy)
        self._signals = [[np.ascontiguousarray(e[k], dtype=float) for e in ex] for k in EXO_NAMES]
        X = np.array([[a.ctypes.data for a in row] for row in self._signals], dtype=np.uintp)
        O = np.zeros((len(self.rec), B, N)) if self.rec else None
        o_rows = np.array([self.rec.index(k) if k in self.rec else -1 for k in OUT_NAMES], dtype=np.int64)
        nlog = compiled.npar + compiled.n_theta
        self.opts = ChunkOptions(X, N, sched.bounds, sched.jump_flags(), O, o_rows,
                                 np.empty((sched.n_chunks, B, nlog)) if log else None)
        self.outputs = {k: O[j] for j, k in enumerate(self.rec)} if self.rec else None
        self.cols = compiled.rst_columns()
        self.rows = None
        self.fields = None              # the packed RST fields as the library's re-solves left them

    def resolve(self, rows, theta, rst):
        # the library's re-solve (the C of the same definition) wherever the run is compiled, so
        # that a scenario's run does not depend on the batch beside it (a boundary where the
        # library stopped for another scenario's jump is re-solved as it would have been), also
        # where the engine re-solves at every boundary (engage_check, the guard's robust check):
        # the packed fields it writes replace numpy's ZOH blocks of those rows
        R, S, T, ok, packed = self.lib.resolve_rows(theta, rst.cur)
        self.fields[rows[ok]] = packed[ok]
        return R, S, T, ok

    def load(self, P):
        self.rows = pack_params_batch(P, self.B)
        # the RST fields as the library's re-solves (or chunk 0's solve) left them, not rebuilt from blocks
        if self.fields is None:
            self.fields = self.rows.copy()
        self.rows[:, self.cols] = self.fields[:, self.cols]

    def run(self, s, c, max_chunks, rst, own=None, guard_thr=0.0, rob=None):
        """``own``: the library re-solves (and holds) at the boundaries it runs through (default:
        where nothing needs the engine at a re-solve, ``compiled.resolve``); ``guard_thr``, ``rob``:
        :meth:`~workbench.sim.compiled.CompiledRunner.run_chunks`'."""
        own = self.lib.resolve if own is None else bool(own) and self.lib.may_resolve
        state = LibraryState.of(self.rows, rst.th_solved, rst.theta_rst, rst.cur if own else None)
        s, n, cur = self.lib.run_chunks(s, c, max_chunks, state, self.opts, guard_thr, rob)
        guard = hold = None
        if cur is not None:
            # the library re-solved: its coefficients, fields and guard verdicts are the run's now
            rst.cur = cur
            self.fields = self.rows.copy()
            guard = self.rows[:, self.lib.guard_column] > 0.5
        if own and self.lib.max_step:
            # the hold flags it set at the last boundary it ran through
            hold = self.rows[:, self.lib.hold_column] > 0.5
        return ChunkRun(s, n, guard, hold)

    def snapshot(self, rst):
        """What a run changes in place or replaces (the packed rows, the re-solves' fields and the
        RST bookkeeping of ``rst``), to run it again from the same start (:meth:`restore`)."""
        return (self.rows.copy(), self.fields.copy(), list(rst.cur), rst.th_solved.copy(), rst.theta_rst.copy())

    def restore(self, snap, rst):
        """The state of :meth:`snapshot` back (the arrays the library writes in place, in place)."""
        rows, fields, cur, th_solved, theta_rst = snap
        self.rows[:] = rows
        self.fields = fields.copy()
        rst.cur = list(cur)
        rst.th_solved[:] = th_solved
        rst.theta_rst[:] = theta_rst

    def set_scalars(self, rows, **values):
        """Per-scenario parameters (:data:`~workbench.sim.compiled.SCALAR_PARAMS`, e.g. ``pay``) of
        ``rows`` set from the (B,) arrays ``values``, in the packed rows the next run reads."""
        L = self.lib.L
        off = param_offsets(L.sizes["xp"], L.sizes["xC1"], L.model_plant)[0]
        for name, v in values.items():
            self.rows[rows, off[name]] = np.asarray(v, float)[rows]

    def schedule(self, n_chunks):
        if self.opts.log is None:
            return None
        return self.lib.schedule_from_log(self.opts.log, n_chunks)
