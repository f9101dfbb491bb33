r"""Uncertainty block structures of the structured singular value μ.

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
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from workbench.errors import SystemShapeError

__all__ = ["Block", "BlockStructure", "as_block_structure", "indicator_matrices"]

_KINDS = ("full", "complex", "real")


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


def indicator_matrices(bs: BlockStructure) -> tuple:
    """0/1 matrices that map per-block scalars onto M's rows and columns.

    Parameters
    ----------
    bs : BlockStructure

    Returns
    -------
    (P_row, P_col) : ((Σc, m), (Σr, m)) ndarray
        ``P_row[k, i] = 1`` when row ``k`` of M belongs to block ``i``, ``P_col`` likewise
        for columns, so a scalar D-scale per block ``d`` (shape ``(m,)``) gives the diagonals
        ``D_L = P_row d`` and ``D_R = P_col d``.
    """
    m = len(bs.blocks)
    C, R = bs.m_shape
    Prow = np.zeros((C, m))
    Pcol = np.zeros((R, m))
    for i, (sr, sc) in enumerate(zip(bs.m_row_slices(), bs.m_col_slices())):
        Prow[sr, i] = 1.0
        Pcol[sc, i] = 1.0
    return Prow, Pcol
