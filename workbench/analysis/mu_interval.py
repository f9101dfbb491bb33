r"""A μ upper bound certified over whole frequency intervals, not grid points.

:func:`mu_bounds` bounds μ at the points of its grid; a peak narrower than the
grid's spacing can lie between them. :func:`certify_intervals` closes that
gap for complex block structures: on each interval between two grid points it
keeps one constant scaling D of an end point and proves, with the Hamiltonian
of the scaled system, that

.. math:: σ̄(D_L M(jω) D_R^{-1}) < β \quad \text{for every } ω \in [ω_a, ω_b],

which bounds μ(M(jω)) ≤ β on the whole interval (a constant D that commutes
with the structure is a valid scaling at every frequency). With ω = 0 and a
last interval [ω_N, ∞) the bound holds on [0, ∞), the set over which
MATLAB's ``robstab`` states its margins. An interval that fails is split and
a new grid point's bound computed; one that still fails after
``max_splits`` splits gets its own level by bisection (the result is then
larger than the grid's peak, and says so).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import control
import numpy as np
import scipy.linalg as sla

from workbench.analysis.blocks import as_block_structure, indicator_matrices
from workbench.analysis.mu_upper import fast_upper_bound, mu_upper_lmi
from workbench.errors import OK, SystemShapeError
from workbench.lti.freq import frequency_response
from workbench.lti.minimal import axis_modes_removed
from workbench.lti.norms import hamiltonian, is_stable

__all__ = ["IntervalCertificate", "certify_intervals", "NOT_CERTIFIED", "DGScaling", "resolvent_deviation",
           "axis_eigenvalues", "state_balanced"]

#: Status of a certificate that could not be given (the reason is in ``reason``).
NOT_CERTIFIED = "not_certified"

#: Relative difference between μ's grid value and this module's own evaluation of the same
#: scaled response above which the μ result is taken to be of another system (see the check).
MISMATCH_RTOL = 1e-3

# An eigenvalue of the Hamiltonian counts as imaginary (a crossing) when |Re λ| is below what
# rounding can move an imaginary eigenvalue by (see axis_eigenvalues). Tangent crossings (σ̄
# touching β) are double eigenvalues that a general eigensolver may move off the axis by
# ~sqrt(eps) relative; their condition numbers are ~1/sqrt(eps), so the bound counts them too,
# and _IMAG_TOL relative to |λ| itself is kept as a floor. Over-counting only costs a split,
# never a wrong certificate.
_IMAG_TOL = 1e-6
# Safety factor on the first-order eigenvalue perturbation bound (LAPACK's backward error is
# a modest multiple of n·eps·‖H‖; the condition numbers are themselves computed).
_COND_SAFETY = 1e3


@dataclass(frozen=True)
class IntervalCertificate:
    r"""μ(M(jω)) ≤ ``bound`` for every ω in [``omega_from``, ∞).

    Attributes
    ----------
    bound : float
        The certified upper bound on :math:`\sup_{ω ≥ ω_{from}} μ(M(jω))` (``inf`` when not
        certified).
    omega_from : float
        0, or the grid's first frequency when M has a pole at ω = 0 (μ is unbounded there).
    grid_peak : float
        The grid's peak upper bound (``MuResult.peak_upper``) the certificate started from.
    level : float
        The level first tried on every interval, ``grid_peak × (1 + rtol)``, or the one asked
        for (``certify_intervals(level=...)``).
    n_intervals : int
        Intervals certified (grid intervals, the tail to ∞ and those added by splits).
    n_splits : int
        Intervals split because neither end point's D proved the level.
    n_raised : int
        Intervals whose level had to be raised above ``level`` (a peak between grid points).
    omega_raised : tuple of float
        Where those intervals start.
    status : str
        ``OK`` or :data:`NOT_CERTIFIED`.
    reason : str
        Why not certified (empty when OK).
    coordinates : str
        The state coordinates the proof was made in: ``"given"`` (those of the system, cancelled
        axis modes removed) or ``"hessenberg"`` (the same realization after an orthogonal
        Hessenberg reduction, tried where the first level was not proved in the given ones).
    """

    bound: float
    omega_from: float
    grid_peak: float
    level: float
    n_intervals: int
    n_splits: int
    n_raised: int
    omega_raised: tuple
    status: str
    reason: str = ""
    coordinates: str = "given"

    @property
    def ok(self) -> bool:
        """The bound is certified (status ``OK``)."""
        return self.status == OK

    @property
    def margin(self) -> float:
        """``1 / bound``: every structured Δ with σ̄(Δ) < this keeps the loop stable, at every
        frequency of [``omega_from``, ∞) (0 when not certified)."""
        return 0.0 if not np.isfinite(self.bound) else (np.inf if self.bound == 0 else 1.0 / self.bound)


class _Scaled:
    """The system with one constant scaling: ``(A, B D_R^{-1}, D_L C, D_L D D_R^{-1})``, and the
    imaginary-axis crossings of its Hamiltonian at each level asked for (cached)."""

    def __init__(self, A, B, C, D, DL, DR):
        DRi = np.linalg.inv(DR)
        self.A, self.B, self.C, self.D = A, B @ DRi, DL @ C, DL @ D @ DRi
        self.DL, self.DR = DL, DR
        self._cross = {}

    def sigma(self, w) -> float:
        """σ̄ of the scaled response at ω = ``w`` (``inf``: the direct term)."""
        if not np.isfinite(w):
            return float(np.linalg.norm(self.D, 2)) if self.D.size else 0.0
        n = self.A.shape[0]
        G = self.C @ np.linalg.solve(1j * w * np.eye(n) - self.A, self.B) + self.D
        return float(np.linalg.norm(G, 2))

    def crossings(self, beta):
        """Frequencies ω ≥ 0 where some singular value of the scaled response equals ``beta``:
        the imaginary eigenvalues jω of the Hamiltonian :math:`H_β`
        (:func:`workbench.lti.norms.hamiltonian`; A stable). None when β is a singular value of
        D (H_β undefined: the caller treats it as a failure)."""
        if beta in self._cross:
            return self._cross[beta]
        sv = np.linalg.svd(self.D, compute_uv=False) if self.D.size else np.zeros(0)
        if np.any(np.abs(sv - beta) <= 1e-9 * beta):
            self._cross[beta] = None
            return None
        self._cross[beta] = axis_eigenvalues(hamiltonian(self.A, self.B, self.C, self.D, beta))
        return self._cross[beta]

    def proves(self, beta, a, b, at) -> bool:
        """σ̄ < ``beta`` on [a, b]: below it at the end point ``at`` and no crossing in [a, b]
        (edges widened by a relative 1e-9 so that a crossing on an edge is not missed)."""
        if not self.sigma(at) < beta:
            return False
        if not np.isfinite(b) and not self.sigma(np.inf) < beta:
            return False
        cr = self.crossings(beta)
        if cr is None:
            return False
        lo, hi = a * (1 - 1e-9), b * (1 + 1e-9) if np.isfinite(b) else np.inf
        return not np.any((cr >= lo) & (cr <= hi))

    def sigma_near(self, c, h):
        """An upper bound on σ̄ of the scaled response over [c − h, c + h] (``inf`` when the
        resolvent bound does not apply), by :func:`resolvent_deviation` on the scaled system
        (in state coordinates balanced by :func:`state_balanced`)."""
        G, dev = resolvent_deviation(*state_balanced(self.A, self.B, self.C), self.D, c, h)
        return float(np.linalg.norm(G, 2)) + dev if np.isfinite(dev) else np.inf


class DGScaling:
    r"""One constant D–G scaling ``(X_L, X_R, G)`` of a structure with real blocks, and the
    frequencies where its inequality :math:`Φ_β(jω) = M^H X_L M + j(GM − M^H G^H) − β^2 X_R`
    loses definiteness (``det Φ_β(jω) = 0``): the imaginary eigenvalues of the Hamiltonian of
    the Popov function :math:`Φ_β(s) = [M; I]^\sim Π [M; I]`,
    ``Π = [[X_L, −jG^H], [jG, −β² X_R]]`` (the KYP lemma's frequency-domain inequality)."""

    def __init__(self, A, B, C, D, XL, XR, G):
        self.A, self.B, self.C, self.D = A, B, C, D
        self.XL, self.XR = 0.5 * (XL + XL.conj().T), 0.5 * (XR + XR.conj().T)
        self.G = np.zeros((B.shape[1], C.shape[0]), complex) if G is None else np.asarray(G, complex)
        self._cross = {}
        Lr = np.linalg.cholesky(self.XR)
        self._Li = np.linalg.inv(Lr)

    def phi0(self, Mw):
        """``M^H X_L M + j(GM − M^H G^H)`` at one response matrix ``Mw`` (Hermitian)."""
        return self._phi0(Mw)

    def _phi0(self, Mw):
        Q = Mw.conj().T @ self.XL @ Mw + 1j * (self.G @ Mw - Mw.conj().T @ self.G.conj().T)
        return 0.5 * (Q + Q.conj().T)

    def sigma(self, w) -> float:
        """The β these scalings prove at ω = ``w`` (``inf``: the direct term)."""
        if not np.isfinite(w):
            Mw = self.D.astype(complex)
        else:
            n = self.A.shape[0]
            Mw = self.C @ np.linalg.solve(1j * w * np.eye(n) - self.A, self.B) + self.D
        S = self._Li @ self._phi0(Mw) @ self._Li.conj().T
        lam = float(np.linalg.eigvalsh(0.5 * (S + S.conj().T)).max())
        return float(np.sqrt(max(lam, 0.0)))

    def _normalized(self):
        """``(B L_R^{-H}, L_L^H C, L_L^H D L_R^{-H}, L_R^{-1} G L_L^{-H})`` with
        ``X_L = L_L L_L^H``, ``X_R = L_R L_R^H``: the same inequality by congruence with
        ``X_L = X_R = I``. D scales spanning six decades make X_R's condition number 1e12, and
        the Popov function's direct term ``R`` as ill-conditioned, though the normalized one
        is not (the complex-cover Barros loop at 1.5e-4 rad/s: no level was provable)."""
        if getattr(self, "_norm", None) is None:
            try:
                Ll = np.linalg.cholesky(self.XL)
            except np.linalg.LinAlgError:
                return None     # X_L not positive definite: not a scaling (the callers fail)
            Lli = np.linalg.inv(Ll)
            self._norm = (self.B @ self._Li.conj().T, Ll.conj().T @ self.C, Ll.conj().T @ self.D @ self._Li.conj().T,
                          self._Li @ self.G @ Lli.conj().T)
        return self._norm

    def crossings(self, beta):
        if beta in self._cross:
            return self._cross[beta]
        A = self.A
        if self._normalized() is None:
            self._cross[beta] = None
            return None
        B, C, D, Gn = self._normalized()
        nR = B.shape[1]
        Pi = np.block([[np.eye(C.shape[0]), -1j * Gn.conj().T], [1j * Gn, -beta ** 2 * np.eye(nR)]])
        T = np.block([[C, D], [np.zeros((nR, A.shape[0])), np.eye(nR)]])
        Pt = T.conj().T @ Pi @ T
        n = A.shape[0]
        Q, S, R = Pt[:n, :n], Pt[:n, n:], Pt[n:, n:]
        try:
            Ri = np.linalg.inv(R)
        except np.linalg.LinAlgError:
            self._cross[beta] = None
            return None
        if np.linalg.cond(R) > 1e12:
            self._cross[beta] = None
            return None
        F = A - B @ Ri @ S.conj().T
        H = np.block([[F, -B @ Ri @ B.conj().T], [-Q + S @ Ri @ S.conj().T, -F.conj().T]])
        self._cross[beta] = axis_eigenvalues(H)
        return self._cross[beta]

    proves = _Scaled.proves

    def sigma_near(self, c, h):
        """An upper bound on the β these scalings prove over [c − h, c + h]: with M = M_c + E,
        ‖E‖ ≤ e (:func:`resolvent_deviation`), Φ_0(M) − Φ_0(M_c) = M_c^H X_L E + E^H X_L M_c
        + E^H X_L E + j(G E − E^H G^H), whose norm is at most 2‖X_L M_c‖ e + ‖X_L‖ e² + 2‖G‖ e;
        its largest eigenvalue moves by at most that times ‖L_R^{-1}‖² (Weyl). Computed in the
        normalized form (X_L = X_R = I, G → L_R^{-1} G L_L^{-H}, M → L_L^H M L_R^{-H}), where
        the factor is 1."""
        if self._normalized() is None:
            return np.inf
        Bn, Cn, Dn, Gn = self._normalized()
        # in the X_L = X_R = I form (the same inequality by congruence) and balanced state
        # coordinates: the bound's ‖CR‖‖RB‖ is not invariant under either, and the unscaled
        # form's ‖X_L‖‖L_R^{-1}‖² with D scales over three decades made it useless next to a
        # slow pole at ω = 0
        Mc, e = resolvent_deviation(*state_balanced(self.A, Bn, Cn), Dn, c, h)
        if not np.isfinite(e):
            return np.inf
        Q = Mc.conj().T @ Mc + 1j * (Gn @ Mc - Mc.conj().T @ Gn.conj().T)
        lam = float(np.linalg.eigvalsh(0.5 * (Q + Q.conj().T)).max())
        n2 = lambda X: float(np.linalg.norm(X, 2))  # noqa: E731
        dphi = 2.0 * n2(Mc) * e + e * e + 2.0 * n2(Gn) * e
        return float(np.sqrt(max(lam + dphi, 0.0)))


def axis_eigenvalues(H) -> np.ndarray:
    r"""``|Im λ|`` (sorted) of the eigenvalues λ of ``H`` that may be imaginary in exact
    arithmetic.

    Notes
    -----
    ``H`` is balanced first (:func:`scipy.linalg.matrix_balance`, a diagonal similarity); the
    computed eigenvalues are exact for ``H + E`` with :math:`‖E‖ ≲ n\,ε\,‖H‖`; a simple
    eigenvalue with left and right eigenvectors ``y, x`` moves by at most
    :math:`‖E‖ / s`, :math:`s = |y^H x| / (‖x‖‖y‖)`, to first order. So λ counts as imaginary
    when

    .. math:: |\mathrm{Re}\,λ| ≤ \max\big(c\, n\, ε\, ‖H‖_F / s,\ 10^{-6} |λ|\big),

    ``c`` = 1000 (:data:`_COND_SAFETY`). A tangent crossing's near-double pair has
    ``s ≈ √ε`` and is counted. The test no longer scales with the spectral radius: with a
    closed-loop pole at −1e-3 beside poles at 1e4 rad/s a tolerance of 1e-6 ρ(H) = 0.013 took
    the eigenvalues ±1e-3 of every :math:`H_β` for crossings, and no level was provable on
    the intervals next to them.
    """
    H = np.asarray(H)
    if H.size == 0:
        return np.zeros(0)
    # balanced first (a diagonal similarity: same eigenvalues): the eigensolver's backward
    # error, and the condition numbers, are those of the balanced matrix
    Hb = sla.matrix_balance(H, permute=False, separate=False)[0]
    ev, yl, xr = sla.eig(Hb, left=True, right=True)
    s = np.abs(np.sum(np.conj(yl) * xr, axis=0)) / (np.linalg.norm(yl, axis=0) * np.linalg.norm(xr, axis=0))
    pert = _COND_SAFETY * H.shape[0] * np.finfo(float).eps * float(np.linalg.norm(Hb, "fro"))
    tol = np.maximum(pert / np.maximum(s, 1e-300), _IMAG_TOL * np.abs(ev))
    return np.sort(np.abs(ev[np.abs(ev.real) <= tol].imag))


def state_balanced(A, B, C):
    r"""``(T^{-1} A T, T^{-1} B, C T)`` with a diagonal T that balances ``[[A, B], [C, 0]]``
    (:func:`scipy.linalg.matrix_balance`, powers of 2: exact in floating point). The transfer
    function is unchanged; :func:`resolvent_deviation`'s ‖CR‖‖RB‖ is smaller."""
    n = A.shape[0]
    if n == 0:
        return A, B, C
    k = max(B.shape[1], C.shape[0])
    Sq = np.zeros((n + k, n + k), complex if np.iscomplexobj(B) or np.iscomplexobj(C) else float)
    Sq[:n, :n], Sq[:n, n:n + B.shape[1]], Sq[n:n + C.shape[0], :n] = A, B, C
    scale = sla.matrix_balance(np.abs(Sq), permute=False, separate=True)[1][0][:n]
    return (A * scale[None, :]) / scale[:, None], B / scale[:, None], C * scale[None, :]


def resolvent_deviation(A, B, C, D, c, h):
    r"""``(M(jc), e)``: the response at ω = c and a bound e on ‖M(jω) − M(jc)‖ for |ω − c| ≤ h.

    Notes
    -----
    With :math:`R = (jcI − A)^{-1}` and :math:`ρ = h‖R‖ < 1`, the resolvent identity gives
    :math:`M(jω) − M(jc) = −j(ω − c)\, CR\,(I + j(ω − c)R)^{-1} RB`, so

    .. math:: ‖M(jω) − M(jc)‖ ≤ \frac{h\,‖CR‖\,‖RB‖}{1 − ρ}.

    It holds next to a pole as close to the axis as A's conditioning allows (where a
    Hamiltonian's eigenvalues near the origin are lost in its imaginary-axis tolerance: a loop
    with a pole at −1e-6 rad/s, on [0, 1e-14] rad/s). Round-off: a backward-stable inverse is
    the exact inverse of :math:`jcI − A + δ` with :math:`‖δ‖ ≲ n\,ε\,‖jcI − A‖`, which moves
    M(jc) by at most :math:`‖CR‖‖RB‖‖δ‖` to first order; ``10 n ε ‖jcI − A‖ ‖CR‖ ‖RB‖`` (a
    growth allowance of 10) is added for it. ``e = inf`` when ρ ≥ 1/2 (the interval is too
    wide for the bound to be useful).
    """
    n = A.shape[0]
    if n == 0:
        return D.astype(complex), 0.0
    T = 1j * c * np.eye(n) - A
    R = np.linalg.inv(T)
    rho = h * float(np.linalg.norm(R, 2))
    Mc = C @ R @ B + D
    if not rho < 0.5:
        return Mc, np.inf
    cr_rb = float(np.linalg.norm(C @ R, 2)) * float(np.linalg.norm(R @ B, 2))
    slack = 10.0 * n * np.finfo(float).eps * float(np.linalg.norm(T, 2)) * cr_rb
    return Mc, h * cr_rb / (1.0 - rho) + slack


def _split_point(a, b):
    if not np.isfinite(b):
        return 10.0 * a if a > 0 else 1.0
    return np.sqrt(a * b) if a > 0 else 0.5 * b


def certify_intervals(system, blocks, mu, *, rtol: float = 1e-3, max_splits: int = 200,
                      max_depth: int = 12, level: float | None = None) -> IntervalCertificate:
    r"""Certify ``mu``'s upper bound on [0, ∞) (between grid points too).

    Parameters
    ----------
    system : control.StateSpace or control.TransferFunction
        The stable continuous-time closed loop M(s) that ``mu`` was computed for.
    blocks : BlockStructure or mussv list
        Its uncertainty structure: complex blocks (constant D, the scaled loop's σ̄ by its
        Hamiltonian), or with real blocks (constant D–G scalings, their frequency-domain
        inequality by the Hamiltonian of its Popov function; near a frequency where real μ
        jumps the interval shrinks until the D-only scaling of the complex cover proves a
        level there).
    mu : MuResult
        :func:`workbench.analysis.mu.mu_bounds` of ``system`` (its grid and its scalings D).
    rtol : float
        The level tried first is ``mu.peak_upper × (1 + rtol)``.
    max_splits : int
        Splits allowed in all; an interval still open after them gets its own level by
        bisection.
    max_depth : int
        Splits allowed down one interval.
    level : float, optional
        Prove this level and no other (e.g. 1: robust performance on every frequency): every
        interval must be proved at ``level``; an interval that is not after its splits, or a
        split point whose grid bound is not below it, makes the result :data:`NOT_CERTIFIED`
        (no level is raised). Default: ``mu.peak_upper × (1 + rtol)``, raised where needed.

    Returns
    -------
    IntervalCertificate

    Notes
    -----
    For a constant D that commutes with every Δ of the structure,
    μ(M(jω)) ≤ σ̄(D_L M(jω) D_R^{-1}) at every ω. On [ω_a, ω_b] with D of the end point
    ω_e: if σ̄(D_L M(jω_e) D_R^{-1}) < β and no singular value of the scaled response equals
    β anywhere in [ω_a, ω_b] (no imaginary eigenvalue jω of the Hamiltonian
    :math:`H_β`, :func:`workbench.lti.norms.hamiltonian`, with ω in the interval), then by continuity
    σ̄ < β on the whole interval. The tail [ω_N, ∞) is one more interval (σ̄ of the direct
    term below β too).

    The proof is as good as the computed eigenvalues of :math:`H_β` (LAPACK's general
    eigensolver on the balanced matrix): an eigenvalue counts as imaginary when its real part
    is within its first-order perturbation bound, 1000·n·ε·‖H‖ over its condition number
    (:func:`axis_eigenvalues`), which covers the ~√eps displacement of a double eigenvalue at
    a tangent crossing; counting too many only costs a split. The D–G inequality is tested in
    its ``X_L = X_R = I`` form (a congruence), so that D scales over many decades do not make
    the Popov function's direct term numerically singular. A split's halves keep the parent's
    scalings (every constant scaling is valid at every frequency; the one of the far end is
    anchored at the split point). Where the crossing test fails on a finite interval (next to a
    pole closer to the axis than its tolerance resolves, such as a weight's pole at −1e-6 rad/s
    beside ω = 0), the interval is also proved when the bound at its centre plus the resolvent
    bound on the response's change across it (:func:`resolvent_deviation`, in the normalized
    form and balanced state coordinates, :func:`state_balanced`) is below the level.

    Where the first level is not proved on every interval (a level was raised, or a fixed
    ``level`` failed), the same realization in orthogonal Hessenberg coordinates
    (:math:`Q^T A Q, Q^T B, C Q`: the same transfer function, reached by a backward stable
    reduction) is certified too and the lower of the two proved bounds returned
    (``coordinates`` says which). Each is a proof for the system's transfer function; the
    Hamiltonian tests' conditioning depends on the coordinates: a loop-shifted controller's
    power-of-two state scaling left a mass-spring-damper's robust-stability channel certified
    1.2 % above its exact peak in the given coordinates, 0.1 % in the Hessenberg ones.
    """
    first = _certify(system, blocks, mu, rtol=rtol, max_splits=max_splits, max_depth=max_depth, level=level)
    if first.status == OK and first.bound <= first.level:
        return first
    # the first level not proved everywhere: the same system in Hessenberg coordinates
    ss = control.ss(system)
    A = np.asarray(ss.A, float)
    if A.shape[0] < 3:
        return first        # already Hessenberg: the same matrices
    _, Q = sla.hessenberg(A, calc_q=True)
    hs = control.ss(Q.T @ A @ Q, Q.T @ np.asarray(ss.B, float), np.asarray(ss.C, float) @ Q, ss.D)
    alt = _certify(hs, blocks, mu, rtol=rtol, max_splits=max_splits, max_depth=max_depth, level=level)
    if alt.status == OK and (first.status != OK or alt.bound < first.bound):
        return dataclasses.replace(alt, coordinates="hessenberg")
    return first


def _certify(system, blocks, mu, *, rtol, max_splits, max_depth, level) -> IntervalCertificate:
    """:func:`certify_intervals` in the coordinates of ``system``."""
    bs = as_block_structure(blocks)
    ss = control.ss(system)
    if not ss.isctime():
        raise SystemShapeError("certify_intervals: a continuous-time system is expected (dt = 0)")
    bs.check_matrix_shape((ss.noutputs, ss.ninputs))
    if not is_stable(ss):
        return _not_certified(mu, "the nominal closed loop is unstable: μ bounds robust stability only "
                              "of a stable loop")
    # the realization mu_bounds evaluated (cancelled axis modes removed; it is not stable
    # with them, so the check above has already refused such a loop)
    ss, _removed = axis_modes_removed(ss)
    if not is_stable(ss):
        return _not_certified(mu, "the nominal closed loop is unstable: μ bounds robust stability only "
                              "of a stable loop")
    A, B, C, D = (np.asarray(x, float) for x in (ss.A, ss.B, ss.C, ss.D))
    w = np.asarray(mu.omega, float)
    if w.size == 0 or not np.all(np.isfinite(w)):
        raise SystemShapeError("certify_intervals: mu has no frequency grid (computed from a matrix?)")
    order = np.argsort(w)
    w = w[order]
    Prow, Pcol = indicator_matrices(bs)
    x_grid = np.log(np.where(np.isfinite(mu.d_scales[order]), mu.d_scales[order], 1.0))
    real = bs.has_real
    if real:
        # each grid point's D–G scalings, and the same D with G dropped (a valid D-only
        # scaling: it bounds the complex cover, and is the one that survives an interval
        # around a frequency where real μ jumps)
        scaled, plain = [], []
        Gs = mu.G if mu.G is not None else np.zeros((len(w),) + (ss.ninputs, ss.noutputs), complex)
        for k in order:
            XL = mu.D_left[k] @ mu.D_left[k].conj().T
            XR = mu.D_right[k] @ mu.D_right[k].conj().T
            scaled.append(DGScaling(A, B, C, D, XL, XR, Gs[k]))
            plain.append(DGScaling(A, B, C, D, XL, XR, None))
    else:
        scaled = [_Scaled(A, B, C, D, mu.D_left[k], mu.D_right[k]) for k in order]
        plain = scaled
    # was mu computed for this system? Its scalings must give its bounds at its grid points
    # (equal on the BFGS path; at most the bound where the LMI's feasible β is the bound).
    # This only identifies the system: the μ of another loop differs by O(1), while two
    # evaluations of one response through different factorizations differ by up to
    # cond(jωI − A)·eps, which reached 1.5e-6 at ω = 0 on a loop with a pole at −1e-6 rad/s
    # (Skogestad & Postlethwaite's p. 325 weight). Hence MISMATCH_RTOL, not 1e-6; the bound
    # itself never rests on these grid values: each interval's level is proved by the
    # Hamiltonian test on its own evaluation and raised where an end point's σ̄ needs it.
    # A wrong system disagrees at (nearly) every grid point; one loop disagrees at a few: next to a
    # near-cancelled pole pair at -1e-6 rad/s (a central controller's copy of a weight's pole) the
    # response at ω = 0 is rounding noise, and an SDP solved 'inaccurate' leaves scalings whose σ̄
    # is a little above the β it recorded. So only a majority of mismatched points is refused as
    # another system; the certificate never rests on these values either way.
    up = np.asarray(mu.upper, float)[order]
    fast = np.asarray(mu.method)[order] == "fast"
    exact = np.asarray(mu.method)[order] == "exact"
    checked, bad = 0, []
    for k, S in enumerate(scaled):
        if exact[k]:
            continue  # closed-form bounds (one real scalar): no scaling attains them
        checked += 1
        sk = S.sigma(w[k])
        if sk > up[k] * (1 + MISMATCH_RTOL) + 1e-12 or (fast[k] and not real and sk < up[k] * (1 - MISMATCH_RTOL) - 1e-12):
            bad.append((w[k], sk, up[k]))
    if bad and len(bad) > checked // 2:
        wk, sk, uk = bad[0]
        raise SystemShapeError("certify_intervals: mu was not computed for this system (its scaled response "
                               f"differs from mu's bound at {len(bad)} of {checked} grid points; at "
                               f"ω = {wk:.4g} it gives {sk:.6g}, mu says {uk:.6g})")
    omega_from = 0.0
    if w[0] > 0:
        if np.any(np.abs(np.linalg.eigvals(A)) <= 1e-12 * max(1.0, np.abs(A).max())):
            omega_from = float(w[0])
    fixed = level is not None
    if fixed and not (np.isfinite(level) and level > 0):
        raise ValueError(f"certify_intervals: level must be a positive finite number, got {level!r}")
    level = float(level) if fixed else float(mu.peak_upper) * (1.0 + rtol)
    level = level if level > 0 else 1e-12
    # intervals as (a, b, scalings to try with the end point each belongs to, depth, start level)
    todo = []

    def at(k):
        return [(scaled[k], w[k])] + ([(plain[k], w[k])] if real else [])

    if omega_from == 0.0 and w[0] > 0:
        todo.append((0.0, w[0], at(0), 0, level))
    for k in range(len(w) - 1):
        if w[k + 1] > w[k]:
            todo.append((w[k], w[k + 1], at(k) + at(k + 1), 0, level))
    todo.append((w[-1], np.inf, at(len(w) - 1), 0, level))
    bound, n_int, n_split, raised = 0.0, 0, 0, []
    while todo:
        a, b, cands, depth, lev = todo.pop()
        if any(S.proves(lev, a, b, at) for S, at in cands) or (
                np.isfinite(b) and any(S.sigma_near(0.5 * (a + b), 0.5 * (b - a)) < lev for S, _ in cands)):
            bound, n_int = max(bound, lev), n_int + 1
            if lev > level:
                raised.append(float(a))
            continue
        if n_split < max_splits and depth < max_depth:
            n_split += 1
            m = _split_point(a, b)
            Mm = frequency_response(ss, np.array([m]))
            near = int(np.argmin(np.abs(np.log((w + 1e-300) / (m + 1e-300)))))
            up, x, *_ = fast_upper_bound(Mm, bs, x0=x_grid[near:near + 1])
            d = np.exp(x[0])
            DLm, DRm = np.diag(Prow @ d).astype(complex), np.diag(Pcol @ d).astype(complex)
            if real:
                bm, (XLm, XRm, Gm), _ = mu_upper_lmi(Mm[0], bs, beta_hi=float(up[0]))
                new = [(DGScaling(A, B, C, D, XLm, XRm, Gm), m), (DGScaling(A, B, C, D, DLm @ DLm, DRm @ DRm, None), m)]
                up = np.array([min(bm, float(up[0]))])
            else:
                new = [(_Scaled(A, B, C, D, DLm, DRm), m)]
            # a bound above the level at the new point: a peak the grid missed, so both halves
            # start at that point's bound (a fixed level cannot be proved there by these scalings)
            if fixed and not float(up[0]) < level:
                return _not_certified(mu, f"the bound at ω = {m:.6g} rad/s is {float(up[0]):.6g}, not below "
                                      f"the level {level:.6g}", level)
            lev_m = max(lev, float(up[0]) * (1.0 + rtol))
            # every scaling is valid at every frequency, so both halves keep the parent's too:
            # one of the far end is re-anchored at m (its σ̄ there, with no crossing on the
            # half, proves the half). Next to ω = 0 the fresh scalings of the split points can
            # be far worse than the grid's (Barros' D,G-K loop: D over nine decades at 2.4e-6
            # rad/s, resolvent bound 906 against 0.96 for the grid point's at 0.01 rad/s).
            near_a = [c for c in cands if c[1] == a]
            near_b = [c for c in cands if c[1] == b]
            todo.append((a, m, near_a + new + [(S, m) for S, _ in near_b], depth + 1, lev_m))
            todo.append((m, b, [(S, m) for S, _ in near_a] + new + near_b, depth + 1, lev_m))
            continue
        if fixed:
            return _not_certified(mu, f"the level {level:.6g} is not proved on [{a:.4g}, {b:.4g}] rad/s after "
                                  f"{n_split} splits", level)
        # out of splits: this interval's own level, by bisection on each candidate scaling
        # (the best end point's alone for complex structures), the lowest one proved kept
        pool = cands if real else [min(cands, key=lambda c: c[0].sigma(c[1]))]
        best_hi = np.inf
        for S, at_w in pool:
            lo, hi = lev, 2.0 * lev
            while not S.proves(hi, a, b, at_w) and hi <= 1e12 * level:
                lo, hi = hi, 2.0 * hi
            if hi > 1e12 * level:
                continue
            for _ in range(40):
                if hi - lo <= rtol * hi:
                    break
                mid = 0.5 * (lo + hi)
                lo, hi = (lo, mid) if S.proves(mid, a, b, at_w) else (mid, hi)
            best_hi = min(best_hi, hi)
        if not np.isfinite(best_hi):
            return _not_certified(mu, f"no level proves the bound on [{a:.4g}, {b:.4g}] rad/s")
        bound, n_int = max(bound, best_hi), n_int + 1
        raised.append(float(a))
    return IntervalCertificate(bound=float(bound), omega_from=omega_from, grid_peak=float(mu.peak_upper),
                               level=level, n_intervals=n_int, n_splits=n_split, n_raised=len(raised),
                               omega_raised=tuple(sorted(raised)), status=OK)


def _not_certified(mu, reason, level=np.nan):
    return IntervalCertificate(bound=np.inf, omega_from=0.0, grid_peak=float(mu.peak_upper), level=level,
                               n_intervals=0, n_splits=0, n_raised=0, omega_raised=(), status=NOT_CERTIFIED,
                               reason=reason)
