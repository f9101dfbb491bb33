r"""Structured singular value (μ): block structures and certified bounds (D-K iteration: :mod:`workbench.dk`).

Conventions (those of MATLAB's ``mussv``)
-----------------------------------------
A block structure is a list of blocks ``Δ_i``; block ``i`` is ``r_i × c_i``.
The perturbation ``Δ = diag(Δ_1, ..., Δ_m)`` is ``Σr × Σc`` and the matrix it
closes the loop around is ``M`` of shape ``Σc × Σr``, so that

.. math::  μ_Δ(M) = \bigl(\min\{σ̄(Δ) : Δ ∈ \mathbf{Δ},\ \det(I - MΔ) = 0\}\bigr)^{-1}.

Rows of ``M`` are partitioned by the ``c_i`` (the outputs that feed ``Δ_i``),
columns by the ``r_i`` (the inputs that ``Δ_i`` drives).  For the paper's
3×5 closed loop (rows ``[z, e1, e2]``, columns ``[w, d1..d4]``) the structure
``[(1, 1), (4, 2)]`` is a 1×1 uncertainty block ``w ← z`` and a 4×2 full
performance block ``d ← e``.

Bounds
------
*Upper bound* (complex blocks): :math:`μ(M) ≤ \inf_D σ̄(D_L M D_R^{-1})` over
the scalings that commute with Δ (a scalar ``d_i`` per full block, a full
Hermitian positive ``D_i`` per repeated scalar block).  For full blocks the
problem is convex in ``x = log d`` (Sezginer–Overton).  It is solved for all
frequencies at once (batched SVDs) from the Perron-vector initialisation
``d_i = sqrt(y_i / x_i)`` of the block-norm matrix (or, on grid refinement,
warm started from the neighbouring frequency's D) in two stages: (1) BFGS
with Armijo backtracking on ``log σ̄``, whose gradient is
``∂ log σ_1 / ∂x_i = ‖u_{1,i}‖² − ‖v_{1,i}‖²`` (exact when σ̄ is simple at the
optimum — then the lower bound matches it); (2) only where the certified
gap is still open (σ̄ repeated at the optimum), BFGS on the smoothed
``log ‖D_L M D_R^{-1}‖_{S_{2p}}`` with the continuation ``p = 2, 8, …, 512, ∞``.
Every evaluated ``D`` gives a valid bound; the smallest σ̄ seen is reported.
With repeated scalar or real
blocks a cvxpy (Clarabel) LMI path bisects on ``β²`` in

.. math:: M^H X_L M + j(G M − M^H G^H) − β^2 X_R ⪯ 0,\quad X ⪰ I

(``G = 0`` for complex-only structures) and the reported β is re-verified
from the returned ``(X, G)`` as the largest generalised eigenvalue of the
pencil, so it never depends on solver tolerances.

*Lower bound*: power iteration of Packard & Doyle (``a ← M Δ̃ a``,
``w ← M^H Δ̃^H w``, ``Δ̃`` aligned block by block with ``(a, w)``) from the
upper bound's singular vectors (and mixes of the top two) and random
restarts where the gap is open; with real blocks a real-perturbation search:
one-parameter families — the complex blocks rotated by ``e^{jψ}`` with the
real blocks at ±1, and ``Δ(θ) = cos θ Δ_1 + sin θ Δ_2`` — are swept and the
points where an eigenvalue of ``MΔ`` becomes real are found by bisection on
its imaginary part.  Every lower bound is *certified*: ``Δ = Δ̃/λ`` is built in the
structure, ``σ_min(I − MΔ)`` is checked to be ≈ 0 and ``σ̄(Δ) = 1/lower``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

from workbench.errors import SystemShapeError, WorkbenchError

__all__ = [
    "Block",
    "BlockStructure",
    "as_block_structure",
    "MuResult",
    "mu_bounds",
    "mu_upper_lmi",
    "frequency_response",
    "DScaleFit",
    "fit_dscale",
    "DKIteration",
    "DKResult",
    "dk_iteration",
]

_KINDS = ("full", "complex", "real")


# ---------------------------------------------------------------------------
# Block structures
# ---------------------------------------------------------------------------
@dataclass(frozen=True)
class Block:
    """One block of an uncertainty structure.

    Parameters
    ----------
    kind : {"full", "complex", "real"}
        ``"full"``: an ``rows × cols`` complex full block; ``"complex"``: a
        repeated complex scalar ``δ I_k``; ``"real"``: a repeated real scalar.
    rows, cols : int
        Size of the block Δ_i (``rows == cols == k`` for scalar blocks).
    """

    kind: str
    rows: int
    cols: int

    def __post_init__(self):
        if self.kind not in _KINDS:
            raise SystemShapeError(f"block kind {self.kind!r} is not one of {_KINDS}")
        if int(self.rows) != self.rows or int(self.cols) != self.cols or self.rows < 1 or self.cols < 1:
            raise SystemShapeError(
                f"block sizes must be positive integers, got rows={self.rows!r}, cols={self.cols!r}")
        if self.kind != "full" and self.rows != self.cols:
            raise SystemShapeError(f"a repeated {self.kind} scalar block must be square, got "
                                   f"{self.rows}x{self.cols}")

    @property
    def is_full(self) -> bool:
        """True for blocks that take a scalar D (full blocks and 1x1 complex scalars)."""
        return self.kind == "full" or (self.kind == "complex" and self.rows == 1)

    def mussv(self) -> tuple:
        """The MATLAB ``mussv`` row for this block."""
        if self.kind == "full":
            return (self.rows, self.cols)
        return (self.rows if self.kind == "complex" else -self.rows, 0)


@dataclass(frozen=True)
class BlockStructure:
    """An uncertainty structure Δ = diag(Δ_1, ..., Δ_m).

    Parameters
    ----------
    blocks : tuple of Block

    Notes
    -----
    Δ is ``n_delta_rows × n_delta_cols = Σr_i × Σc_i``; the matrix M it is
    wrapped around is ``Σc_i × Σr_i`` (``m_shape``).
    """

    blocks: tuple

    def __post_init__(self):
        if len(self.blocks) == 0:
            raise SystemShapeError("a block structure needs at least one block")
        for b in self.blocks:
            if not isinstance(b, Block):
                raise SystemShapeError(f"BlockStructure.blocks must be Block objects, got {b!r}")

    @classmethod
    def from_mussv(cls, rows) -> "BlockStructure":
        """Build from MATLAB ``mussv`` compact form.

        Parameters
        ----------
        rows : sequence of (int, int)
            ``(r, c)`` with ``c > 0``: complex full ``r × c`` block;
            ``(k, 0)``: repeated complex scalar of size ``k``;
            ``(-k, 0)``: repeated real scalar of size ``k``.
        """
        out = []
        arr = list(rows)
        if len(arr) == 0:
            raise SystemShapeError("empty block list: expected e.g. [(1, 1), (4, 2)]")
        for i, row in enumerate(arr):
            try:
                r, c = (int(v) for v in row)
                if (r, c) != tuple(float(v) for v in row):
                    raise ValueError
            except (TypeError, ValueError):
                raise SystemShapeError(
                    f"block {i}: expected an integer pair (r, c), got {row!r}") from None
            if c > 0 and r > 0:
                out.append(Block("full", r, c))
            elif c == 0 and r > 0:
                out.append(Block("complex", r, r))
            elif c == 0 and r < 0:
                out.append(Block("real", -r, -r))
            else:
                raise SystemShapeError(
                    f"block {i}: ({r}, {c}) is not a mussv block; expected (r, c) with r, c > 0 "
                    f"(full), (k, 0) (repeated complex) or (-k, 0) (repeated real)")
        return cls(tuple(out))

    @property
    def n_delta_rows(self) -> int:
        return sum(b.rows for b in self.blocks)

    @property
    def n_delta_cols(self) -> int:
        return sum(b.cols for b in self.blocks)

    @property
    def m_shape(self) -> tuple:
        """Shape ``(Σc, Σr)`` that M must have."""
        return (self.n_delta_cols, self.n_delta_rows)

    @property
    def has_real(self) -> bool:
        return any(b.kind == "real" for b in self.blocks)

    @property
    def all_full(self) -> bool:
        """True when every block takes a scalar D (the fast path applies)."""
        return all(b.is_full for b in self.blocks)

    def mussv(self) -> list:
        return [b.mussv() for b in self.blocks]

    def m_row_slices(self) -> list:
        """Slices of M's rows belonging to each block (length c_i)."""
        out, k = [], 0
        for b in self.blocks:
            out.append(slice(k, k + b.cols))
            k += b.cols
        return out

    def m_col_slices(self) -> list:
        """Slices of M's columns belonging to each block (length r_i)."""
        out, k = [], 0
        for b in self.blocks:
            out.append(slice(k, k + b.rows))
            k += b.rows
        return out

    def check_matrix_shape(self, shape) -> None:
        """Raise SystemShapeError when M's shape does not match the structure."""
        rows, cols = shape[-2], shape[-1]
        if (rows, cols) != self.m_shape:
            raise SystemShapeError(
                f"block structure {self.mussv()} needs M of shape (sum c, sum r) = "
                f"{self.m_shape} (Δ is {self.n_delta_rows}x{self.n_delta_cols}), but M is "
                f"{rows}x{cols}")

    def assemble(self, parts) -> np.ndarray:
        """Block-diagonal Δ (Σr × Σc) from per-block matrices."""
        D = np.zeros((self.n_delta_rows, self.n_delta_cols), dtype=complex)
        for sr, sc, p in zip(self.m_col_slices(), self.m_row_slices(), parts):
            D[sr, sc] = p
        return D

    def norm(self, delta) -> float:
        """σ̄(Δ) = max over blocks of σ̄(Δ_i) (Δ given as Σr × Σc)."""
        return max(np.linalg.norm(delta[sr, sc], 2) for sr, sc in
                   zip(self.m_col_slices(), self.m_row_slices()))

    def contains(self, delta, tol=1e-9) -> bool:
        """Is ``delta`` block diagonal and of the right kind in every block?"""
        delta = np.asarray(delta)
        if delta.shape != (self.n_delta_rows, self.n_delta_cols):
            return False
        mask = np.zeros(delta.shape, bool)
        scale = max(1.0, np.abs(delta).max())
        for b, sr, sc in zip(self.blocks, self.m_col_slices(), self.m_row_slices()):
            mask[sr, sc] = True
            blk = delta[sr, sc]
            if b.kind != "full":
                d0 = blk[0, 0]
                if np.abs(blk - d0 * np.eye(b.rows)).max() > tol * scale:
                    return False
                if b.kind == "real" and abs(d0.imag) > tol * scale:
                    return False
        return np.abs(delta[~mask]).max(initial=0.0) <= tol * scale


def as_block_structure(blocks) -> BlockStructure:
    """Accept a :class:`BlockStructure`, a list of :class:`Block` or mussv pairs."""
    if isinstance(blocks, BlockStructure):
        return blocks
    if isinstance(blocks, Block):
        return BlockStructure((blocks,))
    blocks = list(np.asarray(blocks).tolist()) if isinstance(blocks, np.ndarray) else list(blocks)
    if blocks and all(isinstance(b, Block) for b in blocks):
        return BlockStructure(tuple(blocks))
    return BlockStructure.from_mussv(blocks)


# ---------------------------------------------------------------------------
# Frequency responses
# ---------------------------------------------------------------------------
def frequency_response(sys, omega) -> np.ndarray:
    """Frequency response of a continuous LTI system as an (n, p, m) array.

    Uses a Hessenberg reduction of A so each frequency costs one
    O(n²) triangular-like solve.
    """
    import control
    import scipy.linalg as sla

    omega = np.asarray(omega, float).ravel()
    ss = control.ss(sys)
    if not (ss.dt is None or ss.dt == 0):
        s = np.exp(1j * omega * (ss.dt if ss.dt is not True else 1.0))
    else:
        s = 1j * omega
    A, B, C, D = (np.asarray(x, float) for x in (ss.A, ss.B, ss.C, ss.D))
    n = A.shape[0]
    out = np.empty((len(omega), C.shape[0], B.shape[1]), complex)
    if n == 0:
        out[:] = D
        return out
    H, Q = sla.hessenberg(A, calc_q=True)
    Bt, Ct = Q.T @ B, C @ Q
    eye = np.eye(n)
    for k, sk in enumerate(s):
        out[k] = Ct @ np.linalg.solve(sk * eye - H, Bt) + D
    return out


def _resonances(sys, zeta_max=0.5):
    """|p| of the lightly damped poles (ζ < zeta_max) of a system."""
    import control
    p = np.asarray(control.ss(sys).poles())
    pk = p[(np.abs(p) > 1e-12) & (np.abs(p.imag) > 0)]
    return np.unique(np.abs(pk[(-pk.real / np.abs(pk)) < zeta_max]))


def _default_grid(sys, n=120):
    import control
    p = np.asarray(control.ss(sys).poles())
    z = []
    try:
        z = np.asarray(control.ss(sys).zeros())
    except Exception:  # pragma: no cover - zeros of non-square systems can fail
        pass
    mags = np.abs(np.concatenate([p, np.asarray(z).ravel()]))
    mags = mags[(mags > 1e-12) & np.isfinite(mags)]
    if mags.size == 0:
        lo, hi = -2.0, 2.0
    else:
        lo = np.floor(np.log10(mags.min())) - 1.0
        hi = np.ceil(np.log10(mags.max())) + 1.0
    grid = np.logspace(lo, hi, n)
    # lightly damped poles: put a point on every resonance
    pk = p[(np.abs(p) > 1e-12) & (np.abs(p.imag) > 0)]
    zeta = -pk.real / np.abs(pk)
    extra = np.abs(pk[zeta < 0.5])
    return np.unique(np.concatenate([grid, extra]))


# ---------------------------------------------------------------------------
# Fast D-scaled upper bound (scalar-D blocks), batched over frequencies
# ---------------------------------------------------------------------------
def _indicators(bs: BlockStructure):
    m = len(bs.blocks)
    C, R = bs.m_shape
    Prow = np.zeros((C, m))
    Pcol = np.zeros((R, m))
    for i, (sr, sc) in enumerate(zip(bs.m_row_slices(), bs.m_col_slices())):
        Prow[sr, i] = 1.0
        Pcol[sc, i] = 1.0
    return Prow, Pcol


def _perron_init(Ms, bs):
    """Perron-vector D: d_i = sqrt(y_i / x_i) for the block-norm matrix."""
    n = Ms.shape[0]
    m = len(bs.blocks)
    B = np.empty((n, m, m))
    rs, cs = bs.m_row_slices(), bs.m_col_slices()
    for i in range(m):
        for j in range(m):
            blk = Ms[:, rs[i], cs[j]]
            B[:, i, j] = np.linalg.norm(blk, 2, axis=(1, 2)) if blk.shape[1] * blk.shape[2] > 1 \
                else np.abs(blk[:, 0, 0])
    scale = B.max(axis=(1, 2), keepdims=True)
    scale[scale == 0] = 1.0
    B = B / scale + 1e-6
    w, V = np.linalg.eig(B)
    k = np.argmax(w.real, axis=1)
    x = np.abs(V[np.arange(n), :, k])
    w2, U = np.linalg.eig(np.swapaxes(B, 1, 2))
    k2 = np.argmax(w2.real, axis=1)
    y = np.abs(U[np.arange(n), :, k2])
    x = np.maximum(x, 1e-12)
    y = np.maximum(y, 1e-12)
    lx = 0.5 * (np.log(y) - np.log(x))
    return lx - lx.mean(axis=1, keepdims=True)


class _FastUpper:
    """Batched evaluation of σ(D_L M D_R^{-1}) and the gradient of its smoothed max."""

    def __init__(self, Ms, bs):
        self.Ms = Ms
        self.Prow, self.Pcol = _indicators(bs)

    def scaled(self, idx, x):
        dl = np.exp(x @ self.Prow.T)      # (n, C)
        dr = np.exp(-(x @ self.Pcol.T))   # (n, R)
        return dl[:, :, None] * self.Ms[idx] * dr[:, None, :]

    def evaluate(self, idx, x, p):
        A = self.scaled(idx, x)
        U, s, Vh = np.linalg.svd(A, full_matrices=False)
        s1 = np.maximum(s[:, 0], 1e-300)
        if np.isinf(p):
            w = np.zeros_like(s)
            w[:, 0] = 1.0
            f = np.log(s1)
        else:
            r = (s / s1[:, None]) ** (2 * p)
            tot = r.sum(axis=1)
            w = r / tot[:, None]
            f = np.log(s1) + np.log(tot) / (2 * p)
        gu = np.einsum("nck,nk,cm->nm", np.abs(U) ** 2, w, self.Prow)
        gv = np.einsum("nkr,nk,rm->nm", np.abs(Vh) ** 2, w, self.Pcol)
        return f, gu - gv, s[:, 0], U, s, Vh


def _fast_upper_bound(Ms, bs, x0=None, p_schedule=(2.0, 8.0, 32.0, 128.0, 512.0, np.inf),
                      max_iter=40, gtol=1e-10):
    """Minimise σ̄(D_L M D_R^{-1}) over log-diagonal D for all frequencies.

    Returns (best σ̄, best x, U, s, Vh at best x, evaluations).
    """
    n = Ms.shape[0]
    m = len(bs.blocks)
    prob = _FastUpper(Ms, bs)
    x = _perron_init(Ms, bs) if x0 is None else np.array(x0, float)
    if m == 1:
        A = Ms
        U, s, Vh = np.linalg.svd(A, full_matrices=False)
        return s[:, 0], np.zeros((n, 1)), U, s, Vh, 1
    all_idx = np.arange(n)
    f, g, s1, U, s, Vh = prob.evaluate(all_idx, x, np.inf)
    best = s1.copy()
    best_x = x.copy()
    best_U, best_s, best_Vh = U, s, Vh
    nev = 1
    if x0 is None:  # D = I is admissible too: the bound never exceeds σ̄(M)
        x_id = np.zeros_like(x)
        _f, _g, s1i, Ui, si, Vhi = prob.evaluate(all_idx, x_id, np.inf)
        take = s1i < best
        best[take], best_x[take] = s1i[take], x_id[take]
        best_U[take], best_s[take], best_Vh[take] = Ui[take], si[take], Vhi[take]
        x = best_x.copy()
        f, g, s1, U, s, Vh = prob.evaluate(all_idx, x, np.inf)
        nev += 2

    def record(idx, xx, s1n, Un, sn, Vhn):
        better = s1n < best[idx]
        if np.any(better):
            ii = idx[better]
            best[ii] = s1n[better]
            best_x[ii] = xx[better]
            best_U[ii] = Un[better]
            best_s[ii] = sn[better]
            best_Vh[ii] = Vhn[better]

    for p in p_schedule:
        f, g, s1, U, s, Vh = prob.evaluate(all_idx, x, p)
        nev += 1
        record(all_idx, x, s1, U, s, Vh)
        H = np.broadcast_to(np.eye(m), (n, m, m)).copy()
        active = np.ones(n, bool)
        for _ in range(max_iter):
            idx = np.nonzero(active)[0]
            if idx.size == 0:
                break
            gi = g[idx]
            d = -np.einsum("nij,nj->ni", H[idx], gi)
            slope = np.einsum("ni,ni->n", d, gi)
            bad = slope >= 0
            if np.any(bad):  # reset to steepest descent
                H[idx[bad]] = np.eye(m)
                d[bad] = -gi[bad]
                slope[bad] = -np.einsum("ni,ni->n", gi[bad], gi[bad])
            alpha = np.ones(idx.size)
            # cap steps at 2 (log units) to stay in a sane region
            dn = np.abs(d).max(axis=1)
            alpha = np.minimum(alpha, 2.0 / np.maximum(dn, 1e-300))
            fi = f[idx]
            accepted = np.zeros(idx.size, bool)
            f_new = fi.copy()
            g_new = gi.copy()
            pending = np.arange(idx.size)
            for _ls in range(30):
                if pending.size == 0:
                    break
                sub = idx[pending]
                xt = x[sub] + alpha[pending, None] * d[pending]
                ft, gt, s1t, Ut, st, Vht = prob.evaluate(sub, xt, p)
                nev += 1
                record(sub, xt, s1t, Ut, st, Vht)
                ok = ft <= fi[pending] + 1e-4 * alpha[pending] * slope[pending]
                okp = pending[ok]
                accepted[okp] = True
                f_new[okp] = ft[ok]
                g_new[okp] = gt[ok]
                alpha[pending[~ok]] *= 0.5
                pending = pending[~ok]
            # BFGS update for accepted steps
            acc = np.nonzero(accepted)[0]
            if acc.size:
                ia = idx[acc]
                sv = alpha[acc, None] * d[acc]
                yv = g_new[acc] - gi[acc]
                sy = np.einsum("ni,ni->n", sv, yv)
                x[ia] = x[ia] + sv
                df = fi[acc] - f_new[acc]
                f[ia] = f_new[acc]
                g[ia] = g_new[acc]
                upd = sy > 1e-14 * np.einsum("ni,ni->n", sv, sv) + 1e-300
                if np.any(upd):
                    ju = ia[upd]
                    rho = 1.0 / sy[upd]
                    S, Y, Hk = sv[upd], yv[upd], H[ju]
                    I = np.eye(m)
                    Lm = I - rho[:, None, None] * S[:, :, None] * Y[:, None, :]
                    H[ju] = Lm @ Hk @ np.swapaxes(Lm, 1, 2) + rho[:, None, None] * S[:, :, None] * S[:, None, :]
                conv = (df < 1e-13 * np.maximum(1.0, np.abs(fi[acc]))) | \
                       (np.abs(g[ia]).max(axis=1) < gtol)
                active[ia[conv]] = False
            rej = np.nonzero(~accepted)[0]
            active[idx[rej]] = False
        x = best_x.copy() if np.isinf(p) else x
    return best, best_x, best_U, best_s, best_Vh, nev


# ---------------------------------------------------------------------------
# Lower bound: power iteration (complex), real-perturbation search (mixed)
# ---------------------------------------------------------------------------
def _align(bs, a, w, real_mode="sign"):
    """Per-block Δ̃ (batched) aligned with right vector a (C) and left vector w (R)."""
    n = a.shape[0]
    Dl = np.zeros((n, bs.n_delta_rows, bs.n_delta_cols), complex)
    for b, sr, sc in zip(bs.blocks, bs.m_col_slices(), bs.m_row_slices()):
        ai = a[:, sc]
        wi = w[:, sr]
        if b.kind == "full":
            na = np.linalg.norm(ai, axis=1)
            nw = np.linalg.norm(wi, axis=1)
            den = np.maximum(na * nw, 1e-300)
            Dl[:, sr, sc] = wi[:, :, None] * np.conj(ai)[:, None, :] / den[:, None, None]
            zero = (na * nw) < 1e-300
            if np.any(zero):  # any unit-norm block will do
                Dl[np.ix_(np.nonzero(zero)[0], np.arange(sr.start, sr.stop), np.arange(sc.start, sc.stop))] = \
                    np.eye(b.rows, b.cols)[None] / 1.0
        else:
            ip = np.einsum("ni,ni->n", np.conj(ai), wi)
            if b.kind == "complex":
                dlt = np.where(np.abs(ip) > 1e-300, ip / np.maximum(np.abs(ip), 1e-300), 1.0)
            else:
                dlt = np.where(ip.real >= 0, 1.0, -1.0).astype(complex)
            k = b.rows
            ii = np.arange(k)
            Dl[:, sr.start + ii, sc.start + ii] = dlt[:, None]
    return Dl


def _spectral(MD):
    """Largest-modulus eigenvalue of a stack of square matrices."""
    ev = np.linalg.eigvals(MD)
    k = np.argmax(np.abs(ev), axis=1)
    return ev[np.arange(ev.shape[0]), k]


def _power_lower(Ms, bs, a0, w0, iters=40, checkpoints=(2, 5, 10, 20, 30)):
    """Packard–Doyle power iteration, batched over (frequency × restart).

    ρ(MΔ̃) is evaluated (by eigenvalues) only at the checkpoints and at the
    last iteration; the best Δ̃ seen is returned with its eigenvalue.
    """
    n = Ms.shape[0]
    C, R = bs.m_shape
    a = a0 / np.maximum(np.linalg.norm(a0, axis=1, keepdims=True), 1e-300)
    w = w0 / np.maximum(np.linalg.norm(w0, axis=1, keepdims=True), 1e-300)
    best = np.zeros(n)
    best_D = np.zeros((n, R, C), complex)
    best_lam = np.ones(n, complex)
    MH = np.conj(np.swapaxes(Ms, 1, 2))
    rng = np.random.default_rng(0)
    for it in range(iters):
        Dt = _align(bs, a, w)
        if it in checkpoints or it == iters - 1:
            MD = Ms @ Dt if C <= R else Dt @ Ms
            lam = _spectral(MD)
            rho = np.abs(lam)
            better = rho > best
            best[better] = rho[better]
            best_D[better] = Dt[better]
            best_lam[better] = lam[better]
        a_new = np.einsum("ncr,nr->nc", Ms, np.einsum("nrc,nc->nr", Dt, a))
        w_new = np.einsum("nrc,nc->nr", MH, np.einsum("nrc,nr->nc", np.conj(Dt), w))
        na = np.linalg.norm(a_new, axis=1, keepdims=True)
        nw = np.linalg.norm(w_new, axis=1, keepdims=True)
        # a null step: restart from a random direction
        za = na[:, 0] < 1e-300
        if np.any(za):
            a_new[za] = rng.standard_normal((za.sum(), C)) + 1j * rng.standard_normal((za.sum(), C))
            na[za] = np.linalg.norm(a_new[za], axis=1, keepdims=True)
        zw = nw[:, 0] < 1e-300
        if np.any(zw):
            w_new[zw] = rng.standard_normal((zw.sum(), R)) + 1j * rng.standard_normal((zw.sum(), R))
            nw[zw] = np.linalg.norm(w_new[zw], axis=1, keepdims=True)
        a, w = a_new / na, w_new / nw
    return best, best_D, best_lam


def _certify(M, bs, Dt, lam, rtol=1e-7):
    """Certify μ ≥ |λ|/σ̄(Δ̃): build Δ = Δ̃/λ and check σ_min(I − MΔ) ≈ 0.

    Returns (lower bound, Δ, residual); lower bound 0 when the check fails.
    """
    C, R = bs.m_shape
    if abs(lam) <= 0 or not np.isfinite(lam):
        return 0.0, None, np.nan
    nrm = bs.norm(Dt)
    if nrm <= 0:
        return 0.0, None, np.nan
    Delta = Dt / lam
    if not bs.contains(Delta, tol=1e-8):
        return 0.0, None, np.nan
    res = np.linalg.svd(np.eye(C) - M @ Delta, compute_uv=False)[-1]
    scale = 1.0 + np.linalg.norm(M, 2) * np.linalg.norm(Delta, 2)
    if res > rtol * scale:
        return 0.0, None, res
    return abs(lam) / nrm, Delta, res


def _sweep_real_eigs(M, bs, family, thetas, best):
    """Along Δ(θ) = family(θ), find θ where an eigenvalue of MΔ(θ) is real.

    Sign changes of Im λ between grid points (eigenvalues matched by
    proximity) are refined by bisection; ``best`` = (value, Δ̃, λ) is updated
    with ``|λ| / σ̄(Δ̃)``.
    """
    evs = [np.linalg.eigvals(M @ family(t)) for t in thetas]
    for k in range(len(thetas) - 1):
        e0, e1 = evs[k], evs[k + 1]
        for lam0 in e0:
            if np.abs(lam0) < 1e-12:
                continue
            lam1 = e1[np.argmin(np.abs(e1 - lam0))]
            if np.sign(lam0.imag) == np.sign(lam1.imag) and abs(lam0.imag) > 1e-13 * abs(lam0):
                continue
            ta, tb, la, lb = thetas[k], thetas[k + 1], lam0, lam1
            for _ in range(60):
                tm = 0.5 * (ta + tb)
                em = np.linalg.eigvals(M @ family(tm))
                lm = em[np.argmin(np.abs(em - la))]
                if np.sign(lm.imag) == np.sign(la.imag):
                    ta, la = tm, lm
                else:
                    tb, lb = tm, lm
                if abs(lm.imag) <= 1e-14 * abs(lm):
                    break
            lam, t = (la, ta) if abs(la.imag) < abs(lb.imag) else (lb, tb)
            D = family(t)
            nD = bs.norm(D)
            if nD <= 0:
                continue
            val = abs(lam.real) / nD
            if val > best[0]:
                best = (val, D, complex(lam.real, 0.0))
    return best


def _real_search(M, bs, rng, n_pairs=4, n_theta=48, seeds=()):
    """Lower bound with real blocks: find Δ in the structure with a real eigenvalue of MΔ.

    Two one-parameter families are swept, each refined by bisection on the
    imaginary part of an eigenvalue of MΔ(θ):

    * phase rotation of the complex blocks, ``Δ(ψ) = diag(±1 reals, e^{jψ} Δ_c)``,
      with Δ_c and the signs of the real blocks taken from the complex power
      iteration's best Δ̃ (``seeds``) and from random vertices;
    * ``Δ(θ) = cos θ Δ_1 + sin θ Δ_2`` between a seed/random Δ_1 and a random Δ_2.

    Returns (best value, Δ̃, λ) with λ real.
    """
    C, R = bs.m_shape
    rs, cs = bs.m_col_slices(), bs.m_row_slices()
    is_real = [b.kind == "real" for b in bs.blocks]

    def rand_delta():
        parts = []
        for b in bs.blocks:
            if b.kind == "full":
                parts.append(rng.standard_normal((b.rows, b.cols)) + 1j * rng.standard_normal((b.rows, b.cols)))
            elif b.kind == "complex":
                parts.append((rng.standard_normal() + 1j * rng.standard_normal()) * np.eye(b.rows))
            else:
                parts.append(rng.choice([-1.0, 1.0]) * (0.5 + rng.random()) * np.eye(b.rows))
        return bs.assemble(parts)

    def realify(D, signs=None):
        D = D.copy()
        for i, (b, sr, sc) in enumerate(zip(bs.blocks, rs, cs)):
            if b.kind == "real":
                v = D[sr, sc][0, 0]
                sg = (1.0 if v.real >= 0 else -1.0) if signs is None else signs[i]
                D[sr, sc] = sg * np.eye(b.rows)
            else:
                nb = np.linalg.norm(D[sr, sc], 2)
                if nb > 0:
                    D[sr, sc] = D[sr, sc] / nb
        return D

    best = (0.0, None, None)
    has_complex = not all(is_real)
    psi = np.linspace(0.0, 2 * np.pi, 65)
    cmask = np.zeros((R, C), bool)
    for b, sr, sc in zip(bs.blocks, rs, cs):
        if b.kind != "real":
            cmask[sr, sc] = True
    bases = [realify(sd) for sd in seeds] + [realify(rand_delta()) for _ in range(2)]
    if has_complex:
        for D0 in bases:
            variants = [D0]
            nreal = sum(is_real)
            for _ in range(min(2 ** nreal - 1, 3)):  # other sign patterns of the real blocks
                variants.append(realify(D0, signs=[rng.choice([-1.0, 1.0]) for _ in bs.blocks]))
            for Dv in variants:
                def fam(t, Dv=Dv):
                    return np.where(cmask, np.exp(1j * t) * Dv, Dv)
                best = _sweep_real_eigs(M, bs, fam, psi, best)
    theta = np.linspace(0.0, np.pi, n_theta + 1)
    pairs = [(sd, rand_delta()) for sd in seeds]
    while len(pairs) < n_pairs + len(seeds):
        pairs.append((rand_delta(), rand_delta()))
    for D1, D2 in pairs:
        best = _sweep_real_eigs(M, bs, lambda t, D1=D1, D2=D2: np.cos(t) * D1 + np.sin(t) * D2, theta, best)
    return best


# ---------------------------------------------------------------------------
# LMI (cvxpy/Clarabel) upper bound with D-G scalings
# ---------------------------------------------------------------------------
def _lmi_blocks(bs):
    import cvxpy as cp
    C, R = bs.m_shape
    xs, gs = [], []
    for b in bs.blocks:
        if b.is_full:
            xs.append(cp.Variable(nonneg=True))
        else:
            xs.append(cp.Variable((b.rows, b.rows), hermitian=True))
        gs.append(cp.Variable((b.rows, b.rows), hermitian=True) if b.kind == "real" else None)
    return xs, gs


def _scaling_mats(bs, xs, gs, value=False):
    """Assemble X_L (C×C), X_R (R×R), G (R×C) from per-block pieces."""
    import cvxpy as cp
    C, R = bs.m_shape
    if value:
        XL = np.zeros((C, C), complex)
        XR = np.zeros((R, R), complex)
        G = np.zeros((R, C), complex)
        for b, x, g, sr, sc in zip(bs.blocks, xs, gs, bs.m_row_slices(), bs.m_col_slices()):
            xv = np.asarray(x.value if hasattr(x, "value") else x)
            if b.is_full:
                XL[sr, sr] = float(np.real(xv)) * np.eye(b.cols)
                XR[sc, sc] = float(np.real(xv)) * np.eye(b.rows)
            else:
                XL[sr, sr] = xv
                XR[sc, sc] = xv
            if g is not None:
                G[sc, sr] = np.asarray(g.value if hasattr(g, "value") else g)
        return XL, XR, G
    rowsL, rowsR, rowsG = [], [], []

    def blockdiag(mats, sizes_r, sizes_c):
        out = []
        for i, Mi in enumerate(mats):
            row = []
            for j in range(len(mats)):
                if i == j:
                    row.append(Mi)
                else:
                    row.append(np.zeros((sizes_r[i], sizes_c[j])))
            out.append(row)
        return cp.bmat(out)

    Lm, Rm, Gm = [], [], []
    for b, x, g in zip(bs.blocks, xs, gs):
        if b.is_full:
            Lm.append(x * np.eye(b.cols))
            Rm.append(x * np.eye(b.rows))
        else:
            Lm.append(x)
            Rm.append(x)
        Gm.append(g if g is not None else np.zeros((b.rows, b.cols)))
    cs = [b.cols for b in bs.blocks]
    rs = [b.rows for b in bs.blocks]
    XL = blockdiag(Lm, cs, cs)
    XR = blockdiag(Rm, rs, rs)
    G = blockdiag(Gm, rs, cs) if bs.has_real else None
    return XL, XR, G


def _verified_beta(M, XL, XR, G):
    """Smallest β for which the given (X, G) prove μ(M) ≤ β (inf if X_R not PD)."""
    Q = np.conj(M.T) @ XL @ M
    if G is not None and np.any(G):
        Q = Q + 1j * (G @ M - np.conj(M.T) @ np.conj(G.T))
    Q = 0.5 * (Q + np.conj(Q.T))
    XR = 0.5 * (XR + np.conj(XR.T))
    XLh = 0.5 * (XL + np.conj(XL.T))
    try:
        L = np.linalg.cholesky(XR)
        np.linalg.cholesky(XLh)
    except np.linalg.LinAlgError:
        return np.inf
    Li = np.linalg.inv(L)
    lam = np.linalg.eigvalsh(Li @ Q @ np.conj(Li.T)).max()
    return float(np.sqrt(max(lam, 0.0)))


def mu_upper_lmi(M, blocks, *, beta_lo=0.0, beta_hi=None, rtol=1e-4, solver="CLARABEL", max_bisect=40):
    r"""μ upper bound of one matrix by the D–G scaling LMI, solved with cvxpy.

    Parameters
    ----------
    M : (Σc, Σr) complex array
    blocks : BlockStructure or mussv list
    beta_lo, beta_hi : float
        Bisection bracket; ``beta_hi`` defaults to σ̄(M) (always valid).
    rtol : float
        Relative width of the final bracket.

    Returns
    -------
    beta : float
        Verified upper bound: the largest generalised eigenvalue of
        ``(M^H X_L M + j(GM − M^H G^H), X_R)`` at the best feasible scalings.
    scalings : tuple (X_L, X_R, G)
    n_solves : int

    Notes
    -----
    Feasibility problem for fixed β: find ``X ⪰ I`` in the commuting set and
    Hermitian ``G`` (nonzero only on real blocks) with
    :math:`M^H X_L M + j(GM − M^H G^H) − β^2 X_R ⪯ 0`.
    """
    import cvxpy as cp
    bs = as_block_structure(blocks)
    M = np.asarray(M, complex)
    bs.check_matrix_shape(M.shape)
    C, R = bs.m_shape
    if beta_hi is None:
        beta_hi = float(np.linalg.norm(M, 2))
    best = (beta_hi, (np.eye(C), np.eye(R), np.zeros((R, C))))
    if beta_hi <= 0:
        return 0.0, best[1], 0
    xs, gs = _lmi_blocks(bs)
    XL, XR, G = _scaling_mats(bs, xs, gs)
    t = cp.Parameter(nonneg=True)
    Q = np.conj(M.T) @ XL @ M
    if G is not None:
        Q = Q + 1j * (G @ M - np.conj(M.T) @ G.H)
    lmi = Q - t * XR
    lmi = 0.5 * (lmi + lmi.H)
    cons = [lmi << 0]
    for b, x in zip(bs.blocks, xs):
        cons.append(x >= 1 if b.is_full else x >> np.eye(b.rows))
    prob = cp.Problem(cp.Minimize(0), cons)
    lo, hi = float(beta_lo), float(beta_hi)
    atol = 1e-9 * hi
    n = 0
    while hi - lo > rtol * hi and hi > atol and n < max_bisect:
        mid = 0.5 * (lo + hi) if lo > 0 else 0.5 * hi
        t.value = mid ** 2
        try:
            prob.solve(solver=solver)
            status = prob.status
        except (KeyboardInterrupt, SystemExit):
            raise
        except BaseException:  # cvxpy SolverError, or a Clarabel (pyo3) panic
            status = "solver_error"
        n += 1
        if status in ("optimal", "optimal_inaccurate"):
            XLv, XRv, Gv = _scaling_mats(bs, xs, gs, value=True)
            bv = _verified_beta(M, XLv, XRv, Gv if bs.has_real else None)
            if bv < best[0]:
                best = (bv, (XLv, XRv, Gv))
            hi = min(hi, max(bv, mid))
            if bv > mid * (1 + 10 * rtol):  # solver claimed feasible but not verified
                lo = max(lo, mid)  # treat as infeasible at this level (conservative)
        else:
            lo = mid
    return best[0], best[1], n


# ---------------------------------------------------------------------------
# Result and driver
# ---------------------------------------------------------------------------
@dataclass(frozen=True)
class MuResult:
    r"""Certified bounds on μ over frequency.

    Attributes
    ----------
    omega : (n,) ndarray
        Frequencies in rad/s (``nan`` for a single matrix given without one).
    upper, lower : (n,) ndarray
        ``lower ≤ μ(M(jω)) ≤ upper`` at each frequency.
    gap : (n,) ndarray
        ``(upper − lower) / upper`` (0 where upper is 0).
    peak_upper, peak_lower : float
        Largest upper / lower bound on the grid.
    peak_omega : float
        Frequency of ``peak_upper``.
    d_scales : (n, m) ndarray
        Per-block scalar D for blocks with a scalar D (normalised so the last
        such block has d = 1); ``nan`` for repeated-scalar blocks (their
        scaling is the matrix block of ``D_left``).
    D_left, D_right : (n, Σc, Σc), (n, Σr, Σr) ndarray
        The scalings of the upper bound, ``upper = σ̄(D_L M D_R^{-1})`` for
        D-only points (``D = X^{1/2}`` on the LMI path).
    G : (n, Σr, Σc) ndarray or None
        G scaling where real blocks exist (LMI path).
    delta_peak : ndarray or None
        Destabilising Δ (in the structure, σ̄(Δ) = 1/peak_lower) at the
        frequency of ``peak_lower``; ``det(I − M Δ) ≈ 0`` there.
    certificate_residual : (n,) ndarray
        σ_min(I − M Δ) of each lower-bound certificate (``nan`` if lower = 0).
    method : (n,) ndarray of str
        ``"fast"`` (BFGS on log D) or ``"lmi"`` (cvxpy D–G bisection).
    status : str
        ``"ok"``; ``"gap"`` when some point's gap exceeds ``gap_tol``;
        ``"grid_not_converged"`` when refinement stopped at ``max_refine``.
    grid_converged : bool
    n_refinements : int
    structure : BlockStructure
    """

    omega: np.ndarray
    upper: np.ndarray
    lower: np.ndarray
    gap: np.ndarray
    peak_upper: float
    peak_lower: float
    peak_omega: float
    d_scales: np.ndarray
    D_left: np.ndarray
    D_right: np.ndarray
    G: np.ndarray | None
    delta_peak: np.ndarray | None
    peak_lower_omega: float
    certificate_residual: np.ndarray
    method: np.ndarray
    status: str
    grid_converged: bool
    n_refinements: int
    structure: BlockStructure
    notes: tuple = field(default=())

    @property
    def ok(self) -> bool:
        return self.status == "ok"

    @property
    def peak_gap(self) -> float:
        return 0.0 if self.peak_upper == 0 else (self.peak_upper - self.peak_lower) / self.peak_upper


def _as_stack(data, omega):
    """Return (stack (n, p, m) complex, omega array or None, system or None)."""
    try:
        import control
        lti_types = (control.StateSpace, control.TransferFunction)
    except Exception:  # pragma: no cover
        lti_types = ()
    if lti_types and isinstance(data, lti_types):
        return None, omega, data
    arr = np.asarray(data)
    if arr.dtype == object or not np.issubdtype(arr.dtype, np.number):
        raise SystemShapeError(f"expected a control.StateSpace/TransferFunction, a matrix or an "
                               f"(n_freq, rows, cols) array, got {type(data).__name__}")
    arr = arr.astype(complex)
    if arr.ndim == 2:
        arr = arr[None]
    elif arr.ndim != 3:
        raise SystemShapeError(f"expected a matrix or an (n_freq, rows, cols) array, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise SystemShapeError("M contains non-finite entries")
    if omega is not None:
        omega = np.asarray(omega, float).ravel()
        if omega.size != arr.shape[0]:
            raise SystemShapeError(f"omega has {omega.size} entries but the response has "
                                   f"{arr.shape[0]} frequencies")
    return arr, omega, None


class _Evaluator:
    """Bounds at a set of frequency points (batched), with warm starts."""

    def __init__(self, bs, *, n_restarts, power_iters, rng, use_lmi, lmi_rtol, solver, gap_tol=1e-3):
        self.bs = bs
        self.gap_tol = gap_tol
        self.n_restarts = n_restarts
        self.power_iters = power_iters
        self.rng = rng
        self.use_lmi = use_lmi
        self.lmi_rtol = lmi_rtol
        self.solver = solver

    def __call__(self, Ms, x0=None):
        bs = self.bs
        n = Ms.shape[0]
        C, R = bs.m_shape
        m = len(bs.blocks)
        Prow, Pcol = _indicators(bs)
        lower = np.zeros(n)
        deltas = [None] * n
        resid = np.full(n, np.nan)
        best_tilde = [[] for _ in range(n)]
        # stage 1: BFGS on log σ̄ itself (exact when σ̄ is simple at the optimum)
        up, x, U, s, Vh, _ = _fast_upper_bound(Ms, bs, x0=x0, p_schedule=(np.inf,))
        self._seeded_lower(Ms, np.arange(n), x, U, s, Vh, lower, deltas, resid, best_tilde)
        # stage 2: where the gap is open, smoothing continuation p = 2 ... 512, ∞
        todo = np.nonzero(lower < up * (1 - 0.1 * self.gap_tol))[0]
        if todo.size and len(bs.blocks) > 1:
            up2, x2, U2, s2, Vh2, _ = _fast_upper_bound(Ms[todo], bs, x0=x[todo])
            better = up2 < up[todo]
            jj = todo[better]
            up[jj], x[jj], U[jj], s[jj], Vh[jj] = up2[better], x2[better], U2[better], s2[better], Vh2[better]
            self._seeded_lower(Ms[todo], todo, x[todo], U[todo], s[todo], Vh[todo], lower, deltas, resid,
                               best_tilde)
        dl = np.exp(x @ Prow.T)
        dr = np.exp(x @ Pcol.T)
        DL = np.zeros((n, C, C))
        DR = np.zeros((n, R, R))
        DL[:, np.arange(C), np.arange(C)] = dl
        DR[:, np.arange(R), np.arange(R)] = dr
        DL = DL.astype(complex)
        DR = DR.astype(complex)
        G = np.zeros((n, R, C), complex) if bs.has_real else None
        method = np.array(["fast"] * n, dtype=object)
        # phase 2: random restarts where the gap is still open
        todo = np.nonzero(lower < up * (1 - 0.1 * self.gap_tol))[0]
        if todo.size and self.n_restarts:
            sa, sw = [], []
            for _ in range(self.n_restarts):
                sa.append(self.rng.standard_normal((todo.size, C)) + 1j * self.rng.standard_normal((todo.size, C)))
                sw.append(self.rng.standard_normal((todo.size, R)) + 1j * self.rng.standard_normal((todo.size, R)))
            self._lower_pass(Ms[todo], todo, sa, sw, lower, deltas, resid, best_tilde, self.power_iters)
        if bs.has_real:
            for k in range(n):
                val, Dt, lam = _real_search(Ms[k], bs, self.rng, seeds=best_tilde[k][:2])
                if val > lower[k]:
                    val, Dl_, r_ = _certify(Ms[k], bs, Dt, lam, rtol=1e-6)
                    if val > lower[k]:
                        lower[k], deltas[k], resid[k] = val, Dl_, r_
        # --- LMI path where scalar D is not the whole commuting set
        if self.use_lmi:
            for k in range(n):
                b, (XL, XR, Gk), _ = mu_upper_lmi(Ms[k], bs, beta_lo=lower[k], beta_hi=up[k],
                                                  rtol=self.lmi_rtol, solver=self.solver)
                if b < up[k]:
                    up[k] = b
                    DL[k] = _sqrtm_h(XL)
                    DR[k] = _sqrtm_h(XR)
                    if G is not None:
                        G[k] = Gk
                    method[k] = "lmi"
        up = np.maximum(up, 0.0)
        return dict(upper=up, lower=lower, x=x, DL=DL, DR=DR, G=G, method=method,
                    deltas=deltas, resid=resid)


def _seeded_lower(self, Ms, where, x, U, s, Vh, lower, deltas, resid, best_tilde):
    """Power iteration seeded by the scaled top singular vectors (and mixes of the top two)."""
    Prow, Pcol = _indicators(self.bs)
    dl = np.exp(x @ Prow.T)
    dr = np.exp(x @ Pcol.T)
    u1 = U[:, :, 0] / dl
    v1 = np.conj(Vh[:, 0, :]) * dr
    seeds_a, seeds_w = [u1], [v1]
    if s.shape[1] > 1:  # combinations within a (near-)repeated top singular space
        u2 = U[:, :, 1] / dl
        v2 = np.conj(Vh[:, 1, :]) * dr
        for ph in (1.0, 1j, -1.0, -1j):
            seeds_a.append(u1 + ph * u2)
            seeds_w.append(v1 + ph * v2)
    self._lower_pass(Ms, where, seeds_a, seeds_w, lower, deltas, resid, best_tilde, 20)


_Evaluator._seeded_lower = _seeded_lower


def _lower_pass(self, Ms, where, seeds_a, seeds_w, lower, deltas, resid, best_tilde, iters):
    """Run the power iteration from the seeds and certify the best candidates."""
    bs = self.bs
    n = Ms.shape[0]
    ns = len(seeds_a)
    Mrep = np.concatenate([Ms] * ns, axis=0)
    rho, Dts, lams = _power_lower(Mrep, bs, np.concatenate(seeds_a), np.concatenate(seeds_w), iters=iters)
    order = np.argsort(-rho.reshape(ns, n), axis=0)
    for k in range(n):
        kk = where[k]
        cand = [j * n + k for j in order[:, k][:3]]
        best_tilde[kk] = [Dts[i] for i in cand] + best_tilde[kk]
        if bs.has_real:
            continue  # complex eigenvalue phases cannot be absorbed by real blocks
        for idx in cand:
            if rho[idx] <= lower[kk]:
                break
            val, Dl_, r_ = _certify(Ms[k], bs, Dts[idx], lams[idx])
            if val > lower[kk]:
                lower[kk], deltas[kk], resid[kk] = val, Dl_, r_
                break


_Evaluator._lower_pass = _lower_pass


def _sqrtm_h(X):
    X = 0.5 * (X + np.conj(X.T))
    w, V = np.linalg.eigh(X)
    return (V * np.sqrt(np.maximum(w, 0))) @ np.conj(V.T)


def mu_bounds(system_or_response, blocks, omega=None, *, rtol: float = 1e-4, adaptive: bool = True,
              method: str = "auto", n_restarts: int = 2, power_iters: int = 40, gap_tol: float = 1e-3,
              max_refine: int = 40, n_grid: int = 120, seed: int = 0, lmi_rtol: float = 1e-4,
              solver: str = "CLARABEL", include_resonances: bool = True) -> MuResult:
    r"""Certified upper and lower bounds of the structured singular value.

    Parameters
    ----------
    system_or_response : control.StateSpace, control.TransferFunction, matrix or (n, rows, cols) array
        The closed loop M(s) (continuous time), one matrix, or a frequency response.
    blocks : BlockStructure, list of Block, or mussv list of (r, c)
        Uncertainty structure; M must be ``Σc × Σr``.
    omega : array_like, optional
        Frequencies (rad/s).  For a system: the initial grid (default: a
        log grid spanning the poles/zeros ± one decade plus every lightly
        damped resonance).  For an array: labels of its frequencies.
    rtol : float
        Adaptive grid: refinement stops when the peak upper bound changes by
        less than ``rtol`` (relative) between two rounds.
    adaptive : bool
        Refine around local maxima (systems only): each round adds, for the
        four largest local maxima, the log-midpoints towards both neighbours
        and the vertex of the parabola through the three points; the grid is
        converged when the peak changed by less than ``rtol`` in the last
        round *and* both neighbours of every refined maximum are within
        ``rtol`` of it (the peak is resolved, not just unchanged).
    include_resonances : bool
        Add the natural frequencies of lightly damped poles (ζ < 0.5) of a
        system that lie inside a user-given ``omega`` range.
    method : {"auto", "fast", "lmi"}
        ``"auto"``: fast BFGS on log D, plus the LMI when the structure has
        repeated scalar or real blocks; ``"lmi"`` always adds the LMI
        (cross-check); ``"fast"`` never (scalar D for every block: valid but
        conservative for repeated blocks).
    n_restarts, power_iters : int
        Random restarts and iterations of the power iteration.
    gap_tol : float
        Status becomes ``"gap"`` when any point has a relative gap above it.

    Returns
    -------
    MuResult

    Notes
    -----
    Upper bound :math:`\bar μ = \inf_{D,G} β` with the D–G condition of
    :func:`mu_upper_lmi`; for complex structures this is
    :math:`\inf_D σ̄(D_L M D_R^{-1})`.  Lower bound
    :math:`\underline μ = ρ(MΔ̃)/σ̄(Δ̃)` for the Δ̃ found by power iteration
    (complex) or real-perturbation search (real blocks); the Δ = Δ̃/λ is
    checked to satisfy det(I − MΔ) ≈ 0.  ``upper ≥ lower`` is asserted.
    The peak values are maxima over the (refined) grid, not a guaranteed
    supremum over all frequencies.
    """
    bs = as_block_structure(blocks)
    if method not in ("auto", "fast", "lmi"):
        raise SystemShapeError(f"method must be 'auto', 'fast' or 'lmi', got {method!r}")
    import warnings
    warnings.filterwarnings("ignore", message="Initializing a Constant with a nested list")
    stack, omega, sys = _as_stack(system_or_response, omega)
    if sys is not None:
        import control
        ss = control.ss(sys)
        bs.check_matrix_shape((ss.noutputs, ss.ninputs))
        if omega is None:
            omega = _default_grid(ss, n_grid)
        else:
            omega = np.unique(np.asarray(omega, float).ravel())
            if include_resonances and omega.size:
                res_w = _resonances(ss)
                res_w = res_w[(res_w >= omega.min()) & (res_w <= omega.max())]
                omega = np.unique(np.concatenate([omega, res_w]))
        if omega.size == 0 or np.any(omega < 0):
            raise SystemShapeError("omega must be a non-empty array of non-negative frequencies")
        stack = frequency_response(ss, omega)
    else:
        bs.check_matrix_shape(stack.shape)
        if omega is None:
            omega = np.full(stack.shape[0], np.nan)
    use_lmi = method == "lmi" or (method == "auto" and not bs.all_full)
    ev = _Evaluator(bs, n_restarts=n_restarts, power_iters=power_iters,
                    rng=np.random.default_rng(seed), use_lmi=use_lmi, lmi_rtol=lmi_rtol, solver=solver,
                    gap_tol=gap_tol)
    res = ev(stack)
    data = {k: (list(v) if k == "deltas" else v) for k, v in res.items()}
    n_ref = 0
    converged = True
    notes = []
    if sys is not None and adaptive and omega.size >= 3:
        converged = False
        prev_peak = data["upper"].max()
        calm = 0
        for n_ref in range(1, max_refine + 1):
            up = data["upper"]
            lo_sorted = omega
            cand = []
            for k in range(len(up)):
                left = up[k - 1] if k > 0 else -np.inf
                right = up[k + 1] if k + 1 < len(up) else -np.inf
                if up[k] >= left and up[k] >= right and up[k] > 0:
                    cand.append(k)
            cand = sorted(cand, key=lambda k: -up[k])[:4]
            lw = np.log(np.maximum(lo_sorted, 1e-300))
            new_w, warm = [], []
            resolved = True
            for k in cand:
                nb = [j for j in (k - 1, k + 1) if 0 <= j < len(up)]
                if min(up[j] for j in nb) < up[k] * (1 - rtol):
                    resolved = False
                for j in nb:
                    a, b = lo_sorted[min(j, k)], lo_sorted[max(j, k)]
                    if (b - a) <= 1e-12 * max(b, 1e-300) or up[j] >= up[k] * (1 - 0.1 * rtol):
                        continue
                    new_w.append(np.sqrt(a * b) if a > 0 else 0.5 * (a + b))
                    warm.append(k)
                if len(nb) == 2 and lo_sorted[k - 1] > 0:
                    # vertex of the parabola through the three points (log ω)
                    x0, x1, x2 = lw[k - 1], lw[k], lw[k + 1]
                    y0, y1, y2 = up[k - 1], up[k], up[k + 1]
                    den = (x1 - x0) * (y1 - y2) - (x1 - x2) * (y1 - y0)
                    if den != 0:
                        xv = x1 - 0.5 * ((x1 - x0) ** 2 * (y1 - y2) - (x1 - x2) ** 2 * (y1 - y0)) / den
                        if x0 < xv < x2 and min(abs(xv - x0), abs(xv - x1), abs(xv - x2)) > 1e-12:
                            new_w.append(float(np.exp(xv)))
                            warm.append(k)
            if resolved and calm >= 1:
                converged = True
                break
            if not new_w:
                converged = resolved
                break
            new_w, first = np.unique(np.asarray(new_w), return_index=True)
            warm = np.asarray(warm)[first]
            keep = ~np.isin(new_w, omega)
            new_w, warm = new_w[keep], warm[keep]
            if new_w.size == 0:
                converged = True
                break
            Mnew = frequency_response(ss, new_w)
            r2 = ev(Mnew, x0=data["x"][warm])
            omega = np.concatenate([omega, new_w])
            order = np.argsort(omega, kind="stable")
            omega = omega[order]
            for key in ("upper", "lower", "x", "DL", "DR", "resid", "method"):
                data[key] = np.concatenate([data[key], r2[key]])[order]
            if data["G"] is not None:
                data["G"] = np.concatenate([data["G"], r2["G"]])[order]
            dl = data["deltas"] + list(r2["deltas"])
            data["deltas"] = [dl[i] for i in order]
            stack = np.concatenate([stack, Mnew])[order]
            peak = data["upper"].max()
            change = abs(peak - prev_peak) / max(peak, 1e-300)
            prev_peak = peak
            calm = calm + 1 if change < rtol else 0
        if not converged:
            notes.append(f"adaptive grid stopped after max_refine={max_refine} rounds")
        if int(np.argmax(data["upper"])) in (0, len(omega) - 1):
            notes.append("the peak is at an end of the frequency grid: widen omega")
    upper, lower = data["upper"], data["lower"]
    viol = lower > upper * (1 + 1e-8) + 1e-12
    if np.any(viol):
        k = int(np.argmax(lower - upper))
        raise AssertionError(f"mu lower bound {lower[k]} exceeds upper bound {upper[k]} at point {k}: "
                             f"internal error, please report")
    lower = np.minimum(lower, upper)
    gap = np.where(upper > 0, (upper - lower) / np.where(upper > 0, upper, 1.0), 0.0)
    kp = int(np.argmax(upper))
    kl = int(np.argmax(lower))
    x = data["x"]
    full_idx = [i for i, b in enumerate(bs.blocks) if b.is_full]
    d_scales = np.full(x.shape, np.nan)
    if full_idx:
        ref = x[:, full_idx[-1]][:, None]
        d_scales[:, full_idx] = np.exp(x[:, full_idx] - ref)
    if np.any(data["method"] == "lmi"):
        d_scales[data["method"] == "lmi"] = np.nan
    status = "ok"
    if np.any(gap > gap_tol):
        status = "gap"
    if not converged:
        status = "grid_not_converged" if status == "ok" else status
    return MuResult(omega=omega, upper=upper, lower=lower, gap=gap, peak_upper=float(upper[kp]),
                    peak_lower=float(lower[kl]), peak_omega=float(omega[kp]), d_scales=d_scales,
                    D_left=data["DL"], D_right=data["DR"], G=data["G"], delta_peak=data["deltas"][kl],
                    peak_lower_omega=float(omega[kl]), certificate_residual=data["resid"],
                    method=np.asarray(data["method"]), status=status, grid_converged=converged,
                    n_refinements=n_ref, structure=bs, notes=tuple(notes))


# ---------------------------------------------------------------------------
# D-K iteration lives in workbench.dk; re-exported here (lazily: dk imports mu)
# ---------------------------------------------------------------------------
_DK_NAMES = ("DScaleFit", "fit_dscale", "DKIteration", "DKResult", "dk_iteration")


def __getattr__(name):
    if name in _DK_NAMES:
        from workbench.analysis import dk
        return getattr(dk, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
