r"""Structured singular value (μ): certified bounds over frequency (the driver).

:func:`mu_bounds` evaluates the closed loop on a frequency grid
(:func:`workbench.lti.freq.frequency_response`), brackets μ at every point
between an upper bound (:mod:`workbench.analysis.mu_upper`: BFGS on log D for
scalar-D blocks, the D–G LMI for repeated or real blocks) and a certified
lower bound (:mod:`workbench.analysis.mu_lower`: a destabilising Δ in the
structure), and refines the grid around the peaks until the peak is resolved.
Block structures and their conventions: :mod:`workbench.analysis.blocks`;
μ-synthesis by D-K iteration: :mod:`workbench.analysis.dk`.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field, fields, replace

import control
import numpy as np

# Block, as_block_structure: also the old names of this module
from workbench.analysis.blocks import Block, BlockStructure, as_block_structure, indicator_matrices  # noqa: F401
from workbench.analysis.mu_lower import certify, power_lower, real_search
from workbench.analysis.mu_upper import REAL_EPS, fast_upper_bound, hermitian_sqrt, mu_upper_lmi
from workbench.analysis.real_margin import real_critical_frequencies
from workbench.errors import GAP, GRID_NOT_CONVERGED, OK, OK_STATUSES, VERIFICATION_FAILED, SystemShapeError
from workbench.lti.freq import default_grid, frequency_response, has_integrator, resonances
from workbench.lti.minimal import axis_modes_removed
from workbench.threads import single_blas_thread

__all__ = ["MuResult", "MuOptions", "mu_bounds", "END_DECADES"]

#: Decades the adaptive grid may push an open end out when the peak sits on it.
END_DECADES = 3.0
#: Relative distance (in log ω) to which the neighbours of a critical frequency of the real
#: blocks are refined when μ drops next to it (a jump, or a nearby smooth maximum).
CRITICAL_RESOLUTION = 1e-4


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
        ``OK``; ``GAP`` when some point's gap exceeds ``gap_tol``;
        ``GRID_NOT_CONVERGED`` when refinement stopped at ``max_refine``
        (constants of :mod:`workbench.errors`).
    grid_converged : bool
    n_refinements : int
    structure : BlockStructure
    notes : tuple of str
    point_status : (n,) ndarray of str
        ``OK``, or ``VERIFICATION_FAILED`` where the two bounds disagreed (the upper bound
        there is then σ̄(M)).
    critical_omegas : ndarray
        With real blocks: the exact frequencies where real μ may jump (on the grid).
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
    point_status: np.ndarray | None = None
    critical_omegas: np.ndarray = field(default_factory=lambda: np.zeros(0))

    @property
    def ok(self) -> bool:
        """Bounds are certified on a converged grid (status ``OK`` or ``GAP``, :data:`OK_STATUSES`)."""
        return self.status in OK_STATUSES

    @property
    def peak_gap(self) -> float:
        """Relative gap ``(peak_upper − peak_lower) / peak_upper`` of the peaks (0 if μ ≡ 0)."""
        return 0.0 if self.peak_upper == 0 else (self.peak_upper - self.peak_lower) / self.peak_upper


def _as_stack(data, omega):
    """Return (stack (n, p, m) complex, omega array or None, system or None)."""
    if isinstance(data, (control.StateSpace, control.TransferFunction)):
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
        if len(bs.blocks) == 1 and bs.blocks[0].kind == "real" and bs.blocks[0].rows == 1:
            return self._real_scalar(Ms)
        n = Ms.shape[0]
        C, R = bs.m_shape
        m = len(bs.blocks)
        Prow, Pcol = indicator_matrices(bs)
        lower = np.zeros(n)
        deltas = [None] * n
        resid = np.full(n, np.nan)
        best_tilde = [[] for _ in range(n)]
        # stage 1: BFGS on log σ̄ itself (exact when σ̄ is simple at the optimum)
        up, x, U, s, Vh, _ = fast_upper_bound(Ms, bs, x0=x0, p_schedule=(np.inf,))
        self._seeded_lower(Ms, np.arange(n), x, U, s, Vh, lower, deltas, resid, best_tilde)
        # stage 2: where the gap is open, smoothing continuation p = 2 ... 512, ∞
        todo = np.nonzero(lower < up * (1 - 0.1 * self.gap_tol))[0]
        if todo.size and len(bs.blocks) > 1:
            up2, x2, U2, s2, Vh2, _ = fast_upper_bound(Ms[todo], bs, x0=x[todo])
            better = up2 < up[todo]
            jj = todo[better]
            up[jj], x[jj], U[jj], s[jj], Vh[jj] = up2[better], x2[better], U2[better], s2[better], Vh2[better]
            self._seeded_lower(Ms[todo], todo, x[todo], U[todo], s[todo], Vh[todo], lower, deltas, resid,
                               best_tilde)
        if bs.has_real:
            # the bounds of real structures hold on the ε-ball around M (mu_upper.REAL_EPS):
            # σ̄(D_L E D_R^{-1}) ≤ ε max d / min d
            eps_k = REAL_EPS * np.linalg.norm(Ms, 2, axis=(1, 2))
            up = up + eps_k * np.exp(x.max(axis=1) - x.min(axis=1))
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
                val, Dt, lam = real_search(Ms[k], bs, self.rng, seeds=best_tilde[k][:2])
                if val > lower[k]:
                    val, Dl_, r_ = certify(Ms[k], bs, Dt, lam,
                                           eps=REAL_EPS * float(np.linalg.norm(Ms[k], 2)))
                    if val > lower[k]:
                        lower[k], deltas[k], resid[k] = val, Dl_, r_
        # --- LMI path where scalar D is not the whole commuting set
        if self.use_lmi:
            for k in range(n):
                b, (XL, XR, Gk), _ = mu_upper_lmi(Ms[k], bs, beta_lo=lower[k], beta_hi=up[k],
                                                  rtol=self.lmi_rtol, solver=self.solver)
                if b < up[k]:
                    up[k] = b
                    DL[k] = hermitian_sqrt(XL)
                    DR[k] = hermitian_sqrt(XR)
                    if G is not None:
                        G[k] = Gk
                    method[k] = "lmi"
        up = np.maximum(up, 0.0)
        return dict(upper=up, lower=lower, x=x, DL=DL, DR=DR, G=G, method=method,
                    deltas=deltas, resid=resid)

    def _real_scalar(self, Ms):
        r"""One real scalar around a 1×1 M: in closed form. On the ε-ball of ``m``,
        :math:`\sup_{|e| ≤ ε} μ(m + e) = |m| + ε` when ``|Im m| ≤ ε`` (a real matrix is within
        ε) and 0 otherwise; the lower bound ``|Re m|`` is certified by ``δ = 1 / Re m``."""
        n = Ms.shape[0]
        m = Ms[:, 0, 0]
        eps = REAL_EPS * np.abs(m)
        near_real = np.abs(m.imag) <= eps
        up = np.where(near_real, np.abs(m) + eps, 0.0)
        lower = np.zeros(n)
        deltas = [None] * n
        resid = np.full(n, np.nan)
        for k in np.nonzero(near_real & (np.abs(m.real) > 0))[0]:
            val, Dl_, r_ = certify(Ms[k], bs := self.bs, np.ones((1, 1), complex), complex(m[k].real),
                                   eps=float(eps[k]) + 1e-300)
            lower[k], deltas[k], resid[k] = val, Dl_, r_
        one = np.ones((n, 1, 1), complex)
        # the scaling behind 0 off the real axis: X = 1, g = |m|² / Im m gives
        # |m|² − 2 g Im m = −|m|² < 0, with room for the neighbouring frequencies
        # (certify_intervals carries it over an interval)
        g = np.where(near_real, 0.0, np.abs(m) ** 2 / np.where(near_real, 1.0, m.imag))
        return dict(upper=up, lower=lower, x=np.zeros((n, 1)), DL=one, DR=one.copy(),
                    G=g.reshape(n, 1, 1).astype(complex), method=np.array(["exact"] * n, dtype=object),
                    deltas=deltas, resid=resid)

    def _seeded_lower(self, Ms, where, x, U, s, Vh, lower, deltas, resid, best_tilde):
        """Power iteration seeded by the scaled top singular vectors (and mixes of the top two)."""
        Prow, Pcol = indicator_matrices(self.bs)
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

    def _lower_pass(self, Ms, where, seeds_a, seeds_w, lower, deltas, resid, best_tilde, iters):
        """Run the power iteration from the seeds and certify the best candidates."""
        bs = self.bs
        n = Ms.shape[0]
        ns = len(seeds_a)
        Mrep = np.concatenate([Ms] * ns, axis=0)
        rho, Dts, lams = power_lower(Mrep, bs, np.concatenate(seeds_a), np.concatenate(seeds_w), iters=iters)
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
                val, Dl_, r_ = certify(Ms[k], bs, Dts[idx], lams[idx])
                if val > lower[kk]:
                    lower[kk], deltas[kk], resid[kk] = val, Dl_, r_
                    break


def _critical_frequencies(ss, bs):
    """The critical frequencies of the real blocks' own channel (rows and columns of the
    real blocks, :func:`workbench.analysis.real_margin.real_critical_frequencies`)."""
    rows, cols, real = [], [], []
    for b, sr, sc in zip(bs.blocks, bs.m_row_slices(), bs.m_col_slices()):
        if b.kind == "real":
            rows += list(range(sr.start, sr.stop))
            cols += list(range(sc.start, sc.stop))
            real.append(b)
    sub = ss[rows, cols] if (len(rows), len(cols)) != (ss.noutputs, ss.ninputs) else ss
    w = real_critical_frequencies(sub, BlockStructure(tuple(real)))
    if w.size > 1:  # the Kronecker pencil gives each crossing twice (u⊗v and v⊗u)
        keep = np.concatenate([[True], np.diff(w) > 1e-9 * np.maximum(w[1:], 1e-300)])
        w = w[keep]
    return w


@dataclass(frozen=True)
class MuOptions:
    """The knobs of :func:`mu_bounds` (each also a keyword of it).

    Attributes
    ----------
    rtol : float
        Adaptive grid: refinement stops when the peak upper bound changes by
        less than ``rtol`` (relative) between two rounds.
    adaptive : bool
        Refine around local maxima (systems only), see :func:`mu_bounds`.
    method : {"auto", "fast", "lmi"}
        ``"auto"``: fast BFGS on log D, plus the LMI when the structure has
        repeated scalar or real blocks; ``"lmi"`` always adds the LMI
        (cross-check); ``"fast"`` never.
    n_restarts, power_iters : int
        Random restarts and iterations of the power iteration.
    gap_tol : float
        Status becomes ``GAP`` when any point has a relative gap above it.
    max_refine : int
        Rounds of the adaptive grid.
    n_grid : int
        Points of the default initial grid.
    seed : int
        Of the power iteration's random starts.
    lmi_rtol : float
        Relative tolerance of the D–G LMI bisection.
    solver : str
        cvxpy solver of the LMI.
    include_resonances : bool
        Add the natural frequencies of lightly damped poles inside a user-given ``omega`` range.
    """

    rtol: float = 1e-4
    adaptive: bool = True
    method: str = "auto"
    n_restarts: int = 2
    power_iters: int = 40
    gap_tol: float = 1e-3
    max_refine: int = 40
    n_grid: int = 120
    seed: int = 0
    lmi_rtol: float = 1e-4
    solver: str = "CLARABEL"
    include_resonances: bool = True

    @classmethod
    def from_kwargs(cls, options: "MuOptions | None" = None, **kw) -> "MuOptions":
        """``options`` (or the defaults) updated by keywords; a keyword that is not a field is a
        :class:`TypeError` naming it."""
        names = {f.name for f in fields(cls)}
        bad = sorted(set(kw) - names)
        if bad:
            raise TypeError(f"mu_bounds: unknown option(s) {bad}; expected some of {sorted(names)}")
        return replace(options if options is not None else cls(), **kw)


@single_blas_thread
def mu_bounds(system_or_response, blocks, omega=None, options: MuOptions | None = None, **kw) -> MuResult:
    r"""Certified upper and lower bounds of the structured singular value.

    Parameters
    ----------
    system_or_response : control.StateSpace, control.TransferFunction, matrix or (n, rows, cols) array
        The closed loop M(s) (continuous time), one matrix, or a frequency response.
    blocks : BlockStructure, list of Block, or mussv list of (r, c)
        Uncertainty structure; M must be ``Σc × Σr``.
    omega : array_like, optional
        Frequencies (rad/s).  For a system: the initial grid (default:
        :func:`workbench.lti.freq.default_grid`: ω = 0 unless the system has
        a pole there, a sparse tail three decades below a log grid that spans
        the poles/zeros ± one decade, and every lightly damped resonance).
        For an array: labels of its frequencies.
    options : MuOptions, optional
        The knobs below, as one object; keywords override its fields.
    rtol : float
        Adaptive grid: refinement stops when the peak upper bound changes by
        less than ``rtol`` (relative) between two rounds.
    adaptive : bool
        Refine around local maxima (systems only): each round adds, for the
        four largest local maxima, the log-midpoints towards both neighbours
        and the vertex of the parabola through the three points; the grid is
        converged when the peak changed by less than ``rtol`` in the last
        round *and* both neighbours of every refined maximum are within
        ``rtol`` of it (the peak is resolved, not just unchanged).  A maximum
        at the grid's top (or at a bottom above DC) pushes that end out half
        a decade a round, up to :data:`END_DECADES` decades; a maximum at a
        bottom above DC adds ω = 0 itself (unless the system has a pole there,
        then the bottom moves down like the top).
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
        Status becomes ``GAP`` when any point has a relative gap above it.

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
    checked to satisfy det(I − MΔ) ≈ 0.  Where ``lower > upper`` would be reported the
    upper bound is replaced by σ̄(M) and that point's ``point_status`` (and the status) is
    ``VERIFICATION_FAILED``.

    *Real blocks.* Real μ is discontinuous in M, so with real blocks both bounds are about the
    ε-ball ``‖E‖ ≤ ε = REAL_EPS ‖M(jω)‖`` (:data:`workbench.analysis.mu_upper.REAL_EPS`,
    1e-10): ``upper ≥ sup_{‖E‖≤ε} μ(M + E)`` (the D–G LMI with a robustness term,
    re-verified with rounding allowance) and ``lower = μ`` of some ``M + E`` in it (the
    certificate's perturbation size is checked). Real μ jumps at the frequencies where the
    real blocks' channel has a real eigenvalue; those are computed exactly
    (:func:`workbench.analysis.real_margin.real_critical_frequencies`, a Kronecker-sum
    pencil, not a grid) and are points of the grid (``critical_omegas``). With one real
    scalar alone, μ is nonzero only there, so ``peak_upper`` is then the exact peak on
    [0, ∞) (to ε). With several real blocks or complex blocks too, ``peak_upper`` is a
    grid value: the bound on every frequency is :func:`certify_intervals`'s (it covers
    mixed structures), and the exact real-parameter margin is
    :func:`workbench.analysis.real_margin.real_stability_margin`.

    *Realization.* Uncontrollable/unobservable modes on the imaginary axis (a cancelled
    integrator) are removed before M(jω) is evaluated (:func:`workbench.lti.minimal.
    axis_modes_removed`, tolerance ``MINIMAL_TOL``), with a note; the bounds then describe
    the transfer function, and the removed modes' internal instability is the caller's to
    judge (``certify_intervals`` refuses such a loop as unstable).
    *Over what set the bounds hold*: ``upper`` and ``lower`` bound μ at each
    grid point, so ``peak_lower`` is a certified lower bound on
    :math:`\sup_ω μ`, while ``peak_upper`` bounds μ on the evaluated points
    only (ω = 0 included with the default grid, the adaptive refinements
    around every resolved local maximum); it is not a certified bound
    between grid points (a peak narrower than the refined spacing could be
    missed). A bound on every frequency is
    :func:`workbench.analysis.mu_interval.certify_intervals` of this result: with status
    ``ok`` its ``bound`` holds on every ω of [``omega_from``, ∞) (``omega_from`` = 0 unless the
    system has a pole at ω = 0), complex and mixed structures alike, for the system as
    evaluated here (axis modes removed as above); ``level=`` proves a given level instead.
    With real blocks every number is about the ε-ball above.
    """
    o = MuOptions.from_kwargs(options, **kw)
    rtol, adaptive, method, n_restarts, power_iters, gap_tol = (o.rtol, o.adaptive, o.method, o.n_restarts,
                                                                 o.power_iters, o.gap_tol)
    max_refine, n_grid, seed, lmi_rtol, solver, include_resonances = (o.max_refine, o.n_grid, o.seed, o.lmi_rtol,
                                                                       o.solver, o.include_resonances)
    bs = as_block_structure(blocks)
    if method not in ("auto", "fast", "lmi"):
        raise SystemShapeError(f"method must be 'auto', 'fast' or 'lmi', got {method!r}")
    # cvxpy warns on every LMI constant built from a nested list (mu_upper_lmi's bisection)
    warnings.filterwarnings("ignore", message="Initializing a Constant with a nested list")
    stack, omega, sys = _as_stack(system_or_response, omega)
    notes = []
    critical = np.zeros(0)
    if sys is not None:
        ss = control.ss(sys)
        bs.check_matrix_shape((ss.noutputs, ss.ninputs))
        # uncontrollable/unobservable modes do not change M(s) but ruin its evaluation next
        # to them (a cancelled pole at the origin): evaluate the minimal part
        ss, removed = axis_modes_removed(ss)
        if removed.size:
            notes.append(f"{removed.size} uncontrollable/unobservable mode(s) removed before evaluating M(jω) "
                         f"(eigenvalues {np.array2string(removed, precision=3)}, on the imaginary axis; lti.minimal); μ "
                         "describes the transfer function, not the internal stability of those modes")
        user_omega = omega is not None
        if omega is None:
            omega = default_grid(ss, n_grid)
        else:
            omega = np.unique(np.asarray(omega, float).ravel())
            if include_resonances and omega.size:
                res_w = resonances(ss)
                res_w = res_w[(res_w >= omega.min()) & (res_w <= omega.max())]
                omega = np.unique(np.concatenate([omega, res_w]))
        if omega.size == 0 or np.any(omega < 0):
            raise SystemShapeError("omega must be a non-empty array of non-negative frequencies")
        if bs.has_real:
            # real μ jumps where the real blocks' channel has a real eigenvalue: those
            # frequencies, exact (real_margin), are points of the grid
            critical = _critical_frequencies(ss, bs)
            if user_omega:
                critical = critical[(critical >= omega.min()) & (critical <= omega.max())]
            omega = np.unique(np.concatenate([omega, critical]))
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
    if sys is not None and adaptive and omega.size >= 3:
        converged = False
        prev_peak = data["upper"].max()
        calm = 0
        top_limit = float(omega[-1]) * 10 ** END_DECADES
        bottom_limit = float(omega[0]) / 10 ** END_DECADES if omega[0] > 0 else np.inf
        dc_ok = not has_integrator(ss)
        for n_ref in range(1, max_refine + 1):
            up = data["upper"]
            lo_sorted = omega
            cand = []
            is_crit = np.isin(omega, critical)
            for k in range(len(up)):
                left = up[k - 1] if k > 0 else -np.inf
                right = up[k + 1] if k + 1 < len(up) else -np.inf
                if up[k] >= left and up[k] >= right and up[k] > 0:
                    cand.append(k)
            cand = sorted(cand, key=lambda k: -up[k])[:4]
            lw = np.log(np.maximum(lo_sorted, 1e-300))
            new_w, warm = [], []
            resolved = True
            # a maximum at an open end of the grid (its top, or a bottom above DC) may lie
            # beyond it: push that end out half a decade a round, up to END_DECADES in all
            if cand and cand[0] == len(up) - 1 and omega[-1] < top_limit:
                new_w.append(float(omega[-1]) * 10 ** 0.5)
                warm.append(cand[0])
                resolved = False
            if cand and cand[0] == 0 and omega[0] > 0:
                # the bottom end: DC itself when the response is finite there, else downwards
                if dc_ok:
                    new_w.append(0.0)
                    warm.append(0)
                    resolved = False
                elif omega[0] > bottom_limit:
                    new_w.append(float(omega[0]) / 10 ** 0.5)
                    warm.append(0)
                    resolved = False
            for k in cand:
                nb = [j for j in (k - 1, k + 1) if 0 <= j < len(up)]
                # a critical frequency of the real blocks may be the point of a jump (μ
                # there exact, its neighbours lower for ever): resolved once its lower
                # neighbours are within CRITICAL_RESOLUTION of it
                if min(up[j] for j in nb) < up[k] * (1 - rtol):
                    if not is_crit[k] or any(up[j] < up[k] * (1 - rtol) and abs(lw[j] - lw[k]) >
                                             CRITICAL_RESOLUTION for j in nb if lo_sorted[j] > 0):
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
        kmax = int(np.argmax(data["upper"]))
        if kmax == len(omega) - 1 or (kmax == 0 and omega[0] > 0):
            notes.append("the peak is at an open end of the frequency grid (pushed out by "
                         f"{END_DECADES:g} decades at most): widen omega")
    upper, lower = data["upper"], data["lower"]
    point_status = np.full(upper.shape, OK, dtype=object)
    viol = lower > upper * (1 + 1e-8) + 1e-12
    if np.any(viol):
        # one of the two is wrong there (a solver's scalings or a certificate near its
        # tolerance): fall back to the plain bound σ̄(M) (+ε), valid for every structure
        for k in np.nonzero(viol)[0]:
            plain = float(np.linalg.norm(stack[k], 2))
            if bs.has_real:
                plain += REAL_EPS * plain
            upper[k] = max(upper[k], plain)
            if lower[k] > upper[k] * (1 + 1e-8) + 1e-12:
                lower[k] = 0.0
                data["deltas"][k] = None
            point_status[k] = VERIFICATION_FAILED
        notes.append(f"{int(viol.sum())} point(s) where the lower bound exceeded the upper bound: upper "
                     "replaced by σ̄(M) there (point_status says which)")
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
    status = OK
    if np.any(gap > gap_tol):
        status = GAP
    if np.any(point_status != OK):
        status = VERIFICATION_FAILED
    if not converged:
        status = GRID_NOT_CONVERGED if status == OK else status
    return MuResult(omega=omega, upper=upper, lower=lower, gap=gap, peak_upper=float(upper[kp]),
                    peak_lower=float(lower[kl]), peak_omega=float(omega[kp]), d_scales=d_scales,
                    D_left=data["DL"], D_right=data["DR"], G=data["G"], delta_peak=data["deltas"][kl],
                    peak_lower_omega=float(omega[kl]), certificate_residual=data["resid"],
                    method=np.asarray(data["method"]), status=status, grid_converged=converged,
                    n_refinements=n_ref, structure=bs, notes=tuple(notes), point_status=point_status,
                    critical_omegas=critical)
