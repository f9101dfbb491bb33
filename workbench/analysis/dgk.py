r"""μ-synthesis with real parameters: D,G-K iteration.

The D,G upper bound of mixed μ (Fan, Tits & Doyle 1991; Young 1996) proves ``μ(M) ≤ β``
with scalings ``X = D^H D ≻ 0`` and Hermitian ``G`` (nonzero on the real blocks only) when

.. math:: M^H X M + j(G M − M^H G) − β^2 X ⪯ 0 .

For a real scalar ``δ ∈ [−1, 1]`` (scalars ``x, g``, ``c = g/(βx)``) this is the complex-μ test
with ``δ`` in the disc through ``±1`` centred at ``jc``: the quadratic form on the channel
``(z, w = δ z)`` is ``Π = [[1, −jc], [jc, −1]]`` (``[1; δ]^H Π [1; δ] = 1 − δ^2 ≥ 0`` for real
δ). As a function of frequency ``jc(ω) = y(jω)`` must be odd real-rational, which no stable
system is. The G step (:func:`g_step`) writes ``y = ŷ − ŷ^~`` with a stable
``ŷ(s) = Σ_k α_k p_k/(s + p_k)`` (fixed poles, two per decade; ``c(ω) = 2 Im ŷ(jω)``, the real
part of ŷ is free) and chooses ``α`` to minimise the smoothed peak
``β (mean_ω (μ̄'(ω)/β)^p)^{1/p}`` of the complex-cover upper bound of the loop with the real
channel's disc at level β (:func:`shift_response`). The multiplier ``Π(s)`` then has the
J-spectral factorization ``Π = Θ^~ J Θ``, ``Θ`` stable with a stable inverse (one Riccati
equation, :func:`j_factor`): the real channel ``(z, w)`` becomes ``(a, b) = Θ (z/β, w)`` with
``|a|^2 − |b|^2 = [z; w]^H Π [z; w]`` on the axis, so the D,G test at level β is the complex
cover's test ``‖b ↦ a‖ ≤ 1`` of a stable plant ``P_h`` (:func:`shifted_plant`, the factor in
scattering form). D step and H∞ K step on ``P_h`` are :mod:`workbench.analysis.dk`'s (the D
step on the complex cover, the K step verified by its recomputed closed-loop norm and poles):
Young's D,G-K iteration with the G scaling fitted on its imaginary part only.

The scaled plant is only the route to a K. Every K is judged on the unscaled loop
``F_l(P, K)``: closed-loop eigenvalues and the mixed μ upper bound of the real structure (with
its certified lower bound); a K is accepted only when that μ decreases. The iteration starts
from the complex-cover D-K controller (:func:`workbench.analysis.dk.dk_iteration`, K steps
chosen by mixed μ), so the result is never worse than it; the final loop's bound is proved on
every frequency where :func:`workbench.analysis.mu_interval.certify_intervals` allows.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, fields, replace
from typing import Callable

import control
import numpy as np
from scipy.optimize import minimize

from workbench.analysis.blocks import Block, BlockStructure, as_block_structure
from workbench.analysis.dk import (DKResult, analysed_controller, dk_iteration, k_step, k_step_options,
                                  riccati_fallback, scale_plant, warm_k_options)
from workbench.analysis.dscale import d_step
from workbench.analysis.mu import MuResult, mu_bounds
from workbench.analysis.mu_interval import certify_intervals
from workbench.analysis.mu_upper import fast_upper_bound
from workbench.errors import (CONVERGED, FAILED, MAX_ITER, SYNTHESIS_FAILED, SYNTHESIS_FAILED_LATER,
                              SystemShapeError)
from workbench.lti.freq import frequency_response
from workbench.lti.norms import hinf_norm, is_stable, lft_lower
from workbench.synthesis import hinfsyn_lmi

__all__ = ["DGKOptions", "DGKIteration", "DGKResult", "RealShift", "dgk_iteration", "g_step", "j_factor", "shift_response",
           "start_fits",
           "shifted_plant", "complex_cover", "g_values"]

# ---------------------------------------------------------------------------
# the shifted cover of a real scalar
# ---------------------------------------------------------------------------
def complex_cover(bs: BlockStructure) -> BlockStructure:
    """The structure with every real scalar taken as a complex scalar (what complex μ sees)."""
    return BlockStructure(tuple(Block("complex", 1, 1) if b.kind == "real" else b for b in bs.blocks))


def centre_poles(omega, per_decade: float = 2.0, band=None) -> np.ndarray:
    """Poles ``p_k`` of the G fit: ``per_decade`` per decade over ``band`` (default the grid's span)."""
    lo, hi = np.log10(band if band is not None else (np.min(omega), np.max(omega)))
    n = max(1, int(round((hi - lo) * per_decade)) + 1)
    return 10.0 ** np.linspace(lo, hi, n)


def g_band(omega, mu_cover, mu_mixed, *, rtol: float = 0.01, pad_decades: float = 0.5):
    """The frequencies where the real structure gives room (complex-cover μ above mixed μ by more
    than ``rtol`` of the peak), widened by ``pad_decades`` each side; None if nowhere."""
    room = (np.asarray(mu_cover) - np.asarray(mu_mixed)) > rtol * float(np.max(mu_cover))
    if not np.any(room):
        return None
    w = np.asarray(omega, float)[room]
    return (max(w.min() / 10 ** pad_decades, np.min(omega)), min(w.max() * 10 ** pad_decades, np.max(omega)))


def _im_basis(poles, omega):
    """``Im 1/(jω + p_k)`` at each ω (rows) and pole (columns)."""
    s = 1j * np.asarray(omega, float)
    return (1.0 / (s[:, None] + np.asarray(poles, float)[None, :])).imag


def g_values(alpha, poles, omega) -> np.ndarray:
    r"""``c(ω) = 2 Im ŷ(jω)`` of ``ŷ(s) = Σ_k α_k p_k / (s + p_k)``: the disc centre ``j c``."""
    return 2.0 * _im_basis(poles, omega) @ (np.asarray(alpha, float) * np.asarray(poles, float))


def _yhat_ss(alpha, poles):
    p = np.asarray(poles, float)
    return -np.diag(p), np.ones((p.size, 1)), (np.asarray(alpha, float) * p)[None, :]


def j_factor(alpha, poles):
    r"""The J-spectral factor of the real scalar's D,G multiplier.

    With ``y = ŷ − ŷ^~`` (odd: ``y(jω) = j c(ω)``) the multiplier
    ``Π = [[1, −y], [y, −1]]`` on ``(z, w)`` is written ``Π = Φ^~ M Φ`` with the stable
    ``Φ = [z; w; ŷ w; ŷ z]``; the stabilizing solution ``X`` of the Riccati equation
    ``A^T X + X A − (X B + S) J (B^T X + S^T) = 0`` (``Q = C^T M C = 0``, ``R = D^T M D = J``) gives
    ``Π = Θ^~ J Θ``, ``Θ(s) = I + F (sI − A)^{-1} B``, ``F = J (B^T X + S^T)``: ``Θ`` stable with a
    stable inverse (``A − B F`` stable), the chain matrix ``(z, w) ↦ (a, b)`` with
    ``|a|^2 − |b|^2 = [z; w]^H Π [z; w]``.

    Returns
    -------
    (A, B, F) : the realization of Θ (``D = I``), or None when the Riccati equation has no
    stabilizing solution.
    """
    import scipy.linalg as sla  # scipy.linalg only here (the module's other numerics are numpy)
    Ay, by, cy = _yhat_ss(alpha, poles)
    k = Ay.shape[0]
    A = sla.block_diag(Ay, Ay)
    B = np.zeros((2 * k, 2))
    B[:k, 1:2] = by      # ŷ w
    B[k:, 0:1] = by      # ŷ z
    S = np.zeros((2 * k, 2))
    S[:k, 0] = -cy[0]
    S[k:, 1] = cy[0]
    J = np.diag([1.0, -1.0])
    try:
        X = sla.solve_continuous_are(A, B, np.zeros((2 * k, 2 * k)), J, s=S)
    except (np.linalg.LinAlgError, ValueError):
        return None
    F = J @ (B.T @ X + S.T)
    if np.linalg.eigvals(A - B @ F).real.max() >= 0:
        return None
    return A, B, F


def shift_response(Ms, channel: int, h, r, beta: float) -> np.ndarray:
    r"""The loop with one real channel's disc cover ``δ ∈ (h + r 𝔻)/β``, frequency by frequency.

    Parameters
    ----------
    Ms : (n, Σc, Σr) complex ndarray
        ``N(jω)`` of the exogenous channels.
    channel : int
        Row (= column) of the real scalar.
    h, r : (n,) complex ndarray
        Centre and radius of the disc (``h = jc``, ``r = \sqrt{1 + c^2}``: the D,G bound's).
    beta : float
        Level the disc is scaled to.

    Returns
    -------
    (n, Σc, Σr) complex ndarray

    Notes
    -----
    With ``w = (h/β) z + w'``, ``z' = r z`` (Sherman–Morrison on the rank-one loop):
    ``N' = N + c N e e^T N / (1 − c N_{ee})``, ``c = h/β``, then row ``channel`` times ``r``.
    """
    c = np.asarray(h, complex) / beta
    col = Ms[:, :, channel]
    row = Ms[:, channel, :]
    den = 1.0 - c * Ms[:, channel, channel]
    out = Ms + (c / den)[:, None, None] * col[:, :, None] * row[:, None, :]
    out[:, channel, :] *= np.asarray(r, complex)[:, None]
    return out


def shifted_plant(P, channel: int, theta_ss, beta: float):
    r"""``P`` with its real channel ``channel`` replaced by the J-spectral factor's.

    The chain matrix ``Θ`` of :func:`j_factor` maps ``(z/β, w) ↦ (a, b)``; in scattering form
    ``(z/β, b) ↦ (a, w)`` (``Θ_{22}`` has feedthrough 1) it closes the channel: the new input is
    ``b``, the new output ``β a`` (the level β carried by the output, so that the K step's γ is
    compared with β on every channel). Same channel order as ``P``.
    """
    A, B, F = theta_ss
    B1, B2 = B[:, :1], B[:, 1:]
    F1, F2 = F[:1], F[1:]
    # scattering form of Θ = (A, B, F, I): D22 = 1, D21 = D12 = 0, D11 = 1
    As = A - B2 @ F2
    Bs = np.hstack([B1, B2])
    Cs = np.vstack([beta * F1, -F2])
    Ds = np.array([[beta, 0.0], [0.0, 1.0]])
    Sig = control.ss(As, Bs, Cs, Ds)        # inputs [z/β, b], outputs [β a, w]
    P = control.ss(P)
    ny, nu = P.noutputs, P.ninputs
    aug = control.append(P, Sig)            # inputs [P.in, z/β, b], outputs [P.out, β a, w]
    Kfb = np.zeros((nu + 2, ny + 2))
    Kfb[channel, ny + 1] = 1.0              # P's input w ← Σ's output w
    Kfb[nu, channel] = 1.0 / beta           # Σ's input z/β ← P's output z
    cl = control.feedback(aug, control.ss([], [], [], Kfb), sign=1)
    ins = [nu + 1 if i == channel else i for i in range(nu)]
    outs = [ny if i == channel else i for i in range(ny)]
    A2, B2_, C2, D2 = (np.asarray(x, float) for x in (cl.A, cl.B, cl.C, cl.D))
    return control.ss(A2, B2_[:, ins], C2[outs, :], D2[np.ix_(outs, ins)])


@dataclass(frozen=True)
class RealShift:
    r"""The G step's scaling of one real scalar.

    Attributes
    ----------
    channel : int
        Row (= column) of the real scalar in the exogenous channels.
    poles, alpha : ndarray
        ``ŷ(s) = Σ_k α_k p_k / (s + p_k)``; the G scaling is ``c(ω) = 2 Im ŷ(jω)``.
    theta : tuple
        ``(A, B, F)`` of the J-spectral factor :func:`j_factor`.
    beta : float
        Level of the scaling (the μ peak of the loop it was made for).
    objective, objective_cover : float
        The smoothed peak of the scaled loop's complex μ with this G and with G = 0.
    """

    channel: int
    poles: np.ndarray
    alpha: np.ndarray
    theta: tuple
    beta: float
    objective: float
    objective_cover: float


def _smoothed_peak(mu, beta, p):
    return float(beta * np.mean((mu / beta) ** p) ** (1.0 / p))


#: Bound on |α_k| (the disc centre c ≈ α at ω = p_k): c = 20 is nearly a half-plane already.
ALPHA_MAX = 20.0


def g_step(Ms, omega, bs_cover: BlockStructure, channels, beta: float, *, p: float = 8.0,
           per_decade: float = 2.0, max_iter: int = 60, mu_mixed=None) -> list:
    r"""Choose the G scaling of each real scalar for the loop with response ``Ms``.

    Parameters
    ----------
    Ms : (n, Σc, Σr) complex ndarray
    omega : (n,) ndarray
    bs_cover : BlockStructure
        The complex cover.
    channels : sequence of int
        Rows of the real scalars.
    beta : float
        Level (the loop's mixed μ peak).
    p : float
        Exponent of the smoothed peak ``β (mean_ω (μ̄'(ω)/β)^p)^{1/p}``.
    per_decade : float
        Poles of ``ŷ`` per decade.
    max_iter : int
        L-BFGS-B iterations.
    mu_mixed : (n,) ndarray, optional
        The loop's mixed μ upper bound: the poles of ``ŷ`` are placed only over the band where
        it is below the complex cover's (:func:`g_band`; the G scaling does nothing elsewhere, and
        every pole is two states of the scaled plant).

    Returns
    -------
    list of (poles, alpha, objective, objective_cover) per channel (one channel at a time).

    Notes
    -----
    ``μ̄'`` is the complex-cover upper bound of the loop with the real channel's disc
    ``δ ∈ (jc + \sqrt{1 + c^2}\, 𝔻)/β`` (:func:`shift_response`): at level β the D,G test
    of the real structure with this G. ``α = 0`` is the complex cover.
    """
    omega = np.asarray(omega, float)
    band = None
    if mu_mixed is not None:
        band = g_band(omega, fast_upper_bound(Ms, bs_cover)[0], mu_mixed)
        if band is None:
            return [(np.ones(1), np.zeros(1), np.nan, np.nan) for _ in channels]
    poles = centre_poles(omega, per_decade, band)
    cur = Ms.copy()
    out = []
    for ch in channels:
        base = cur.copy()

        def objective(alpha):
            c = g_values(alpha, poles, omega)
            Mp = shift_response(base, ch, 1j * c, np.sqrt(1.0 + c * c), beta)
            if not np.all(np.isfinite(Mp)):
                return 1e6
            mu = fast_upper_bound(Mp, bs_cover, p_schedule=(np.inf,), max_iter=25)[0]
            return _smoothed_peak(mu, beta, p)

        a0 = np.zeros(poles.size)
        j0 = objective(a0)
        res = minimize(objective, a0, method="L-BFGS-B", bounds=[(-ALPHA_MAX, ALPHA_MAX)] * poles.size,
                       options={"maxiter": max_iter, "eps": 1e-4})
        alpha = np.asarray(res.x, float) if res.fun < j0 else a0
        out.append((poles, alpha, float(min(res.fun, j0)), j0))
        c = g_values(alpha, poles, omega)
        cur = shift_response(base, ch, 1j * c, np.sqrt(1.0 + c * c), beta)
    return out


# ---------------------------------------------------------------------------
# results
# ---------------------------------------------------------------------------
@dataclass(frozen=True)
class DGKIteration:
    """One G step, D step and K step, judged on the unscaled loop.

    Attributes
    ----------
    index : int
    mu_peak, mu_peak_lower : float
        Mixed μ upper / certified lower peak of ``F_l(P, K)`` on the grid (``inf`` if unstable).
    mu_peak_cover : float
        Complex-cover μ upper peak of the same loop.
    shifted_peak : float
        Complex μ peak of the shifted loop of the controller the scalings were made for.
    gamma, gamma_bound : float
        ``‖F_l(P_s, K)‖_∞`` of the K step on the scaled shifted plant, and the same norm of the
        previous controller (the K step's optimum cannot exceed it).
    accepted : bool
        Its mixed μ is below the best so far (by ``improve_rtol``).
    controller_order, scaled_plant_order : int
    k_step, synthesis_status : str
    closed_loop_stable : bool
    shifts : tuple of RealShift
    time_s, cpu_s : float
    evaluation_agreement : float
        Of the unscaled loop (:func:`workbench.analysis.dk.analysed_controller`; ``nan`` if no K).
    K : control.StateSpace or None
    """

    index: int
    mu_peak: float
    mu_peak_lower: float
    mu_peak_cover: float
    shifted_peak: float
    gamma: float
    gamma_bound: float
    accepted: bool
    controller_order: int
    scaled_plant_order: int
    k_step: str
    synthesis_status: str
    closed_loop_stable: bool
    shifts: tuple = field(default=(), repr=False)
    time_s: float = 0.0
    cpu_s: float = 0.0
    evaluation_agreement: float = np.nan
    K: object = field(default=None, repr=False, compare=False)


@dataclass(frozen=True)
class DGKResult:
    """Outcome of :func:`dgk_iteration`.

    Attributes
    ----------
    K : control.StateSpace or None
        Best verified controller (smallest mixed μ upper peak on the grid).
    mu_peak, mu_peak_lower : float
        Mixed μ upper / certified lower peak of its loop on the final grid (adaptive unless
        ``final_adaptive=False``): the upper bound holds at those frequencies.
    certified_bound : float
        Upper bound on mixed μ over every frequency of ``[0, ∞)``
        (:func:`workbench.analysis.mu_interval.certify_intervals`; ``nan`` if not run or not
        certified).
    certificate : IntervalCertificate or None
    mu : MuResult or None
    cover : DKResult
        The complex-cover D-K iteration the D,G-K started from (its ``K`` judged by mixed μ).
    cover_mu_peak, cover_mu_peak_lower : float
        Mixed μ upper / certified lower peak of the complex-cover controller on the same grid as
        ``mu_peak``.
    iterations : tuple of DGKIteration
    best_iteration : int
        ``-1``: the complex-cover controller stayed best.
    status, reason : str
        ``CONVERGED`` (a K step did not lower mixed μ), ``MAX_ITER``, ``SYNTHESIS_FAILED`` (no
        complex-cover start), ``SYNTHESIS_FAILED_LATER`` (a D,G-K K step gave no stabilising K).
    wall_time_s, cpu_time_s : float
    """

    K: object
    mu_peak: float
    mu_peak_lower: float
    certified_bound: float
    certificate: object
    mu: MuResult | None
    cover: DKResult
    cover_mu_peak: float
    cover_mu_peak_lower: float
    iterations: tuple
    best_iteration: int
    status: str
    reason: str
    wall_time_s: float
    cpu_time_s: float

    @property
    def ok(self) -> bool:
        """A verified controller exists (the D,G-K's or the complex-cover start's; with
        ``SYNTHESIS_FAILED_LATER`` a D,G-K K step gave none and the best earlier one stands)."""
        return self.K is not None and self.status in (CONVERGED, MAX_ITER, SYNTHESIS_FAILED_LATER)

    @property
    def controller_order(self) -> int:
        return int(self.K.nstates) if self.K is not None else -1


# ---------------------------------------------------------------------------
# the iteration
# ---------------------------------------------------------------------------
@dataclass(frozen=True)
class DGKOptions:
    """The knobs of :func:`dgk_iteration` (each also a keyword of it; its docstring says what
    each does)."""

    max_iter: int = 4
    dk_max_iter: int = 6
    omega: object = None
    p: float = 8.0
    improve_rtol: float = 1e-3
    synthesize: Callable | None = None
    synth_options: dict | None = None
    fallback: object = "auto"
    fit_tol: float = 0.01
    max_fit_order: int = 4
    bounded_fits: bool = True
    final_adaptive: bool = True
    certify: bool = True
    callback: Callable | None = None

    @classmethod
    def from_kwargs(cls, options: "DGKOptions | None" = None, **kw) -> "DGKOptions":
        """``options`` (or the defaults) updated by keywords; a keyword that is not a field is a
        :class:`TypeError` naming it."""
        names = {f.name for f in fields(cls)}
        bad = sorted(set(kw) - names)
        if bad:
            raise TypeError(f"dgk_iteration: unknown option(s) {bad}; expected some of {sorted(names)}")
        return replace(options if options is not None else cls(), **kw)


def start_fits(start: DKResult):
    """The D-scale fits the start's best controller was synthesized with: the warm start of
    the first D,G-K D step.

    Parameters
    ----------
    start : DKResult

    Returns
    -------
    tuple of DScaleFit (the last block's entry None, d = 1), or None when the best controller
    was synthesized unscaled (the first K step) or the start has no controller.
    """
    its = [it for it in start.iterations if it.index == start.best_iteration]
    fits = tuple(its[0].fits) if its else ()
    return fits if fits and all(f is not None for f in fits[:-1]) else None


def dgk_iteration(P, nmeas: int, ncon: int, blocks, options: DGKOptions | None = None, *,
                  start: DKResult | None = None, **kw) -> DGKResult:
    r"""μ-synthesis with real scalar blocks: the complex-cover D-K, then D,G-K steps.

    Parameters
    ----------
    P : control.StateSpace
        Generalized plant, inputs ``[w; u]``, outputs ``[z; y]`` (as :func:`dk_iteration`).
    nmeas, ncon : int
    blocks : BlockStructure or mussv list
        With at least one real 1×1 scalar (``(-1, 0)``); complex full blocks otherwise, the
        last block's scale fixed to 1.
    options : DGKOptions, optional
        The knobs below as one object; keywords override its fields (a keyword that is not
        one is a :class:`TypeError`).
    max_iter : int
        D,G-K steps after the complex-cover start.
    dk_max_iter : int
        K steps of the complex-cover D-K start (ignored when ``start`` is given).
    omega : array, optional
        Frequency grid (default: the D-K start's).
    p : float
        Exponent of the G step's smoothed peak.
    improve_rtol : float
        A K is accepted when its mixed μ peak is below the best by more than this (relative);
        the iteration stops at the first K that is not.
    synthesize, synth_options, fallback, fit_tol, max_fit_order
        As :func:`workbench.analysis.dk.dk_iteration` (the K step and the D step).
    bounded_fits : bool
        Keep every D fit within its data's magnitude range
        (:func:`workbench.analysis.dscale.d_step` ``bounded``; default True: unbounded, the
        fits of Barros' D,G-K steps ran four decades below their data and the scaled plant's
        K step failed in every route for minutes).
    final_adaptive : bool
        Re-analyse the best loop's mixed μ on an adaptive grid (:func:`workbench.analysis.mu.mu_bounds`'
        default, from ω = 0), on which the certificate is then built.
    certify : bool
        Prove the best loop's mixed μ bound on every frequency
        (:func:`workbench.analysis.mu_interval.certify_intervals`).
    start : DKResult, optional
        A finished complex-cover D-K run of the same ``P`` and ``blocks`` (reused, not rerun).
    callback : callable, optional
        ``callback(iteration)`` with each :class:`DGKIteration`.

    Returns
    -------
    DGKResult

    Notes
    -----
    One step from the best loop ``N = F_l(P, K)`` (mixed μ peak β):
    G step (:func:`g_step`): the centre ``h`` of each real scalar's disc cover
    ``δ ∈ h + r 𝔻`` minimising the smoothed peak of the shifted loop's complex μ; radius fit
    ``|r| ≥ \sqrt{(1 + |Re h|)^2 + (Im h)^2}``; shifted plant ``P_h`` (:func:`shifted_plant`);
    D step on ``F_l(P_h, K)`` (:func:`workbench.analysis.dscale.d_step`, complex cover);
    K step ``min_K ‖F_l(D P_h D^{-1}, K)‖_∞`` (:func:`workbench.analysis.dk.k_step`, verified
    by its recomputed closed-loop norm and poles). The new K counts only through the mixed μ of
    the unscaled ``F_l(P, K)``.
    """
    t0, c0 = time.perf_counter(), time.process_time()
    o = DGKOptions.from_kwargs(options, **kw)
    max_iter, dk_max_iter, omega, p, improve_rtol = o.max_iter, o.dk_max_iter, o.omega, o.p, o.improve_rtol
    synthesize, synth_options, fallback, fit_tol = o.synthesize, o.synth_options, o.fallback, o.fit_tol
    max_fit_order, final_adaptive, certify, callback = o.max_fit_order, o.final_adaptive, o.certify, o.callback
    bs = as_block_structure(blocks)
    if not bs.has_real:
        raise SystemShapeError(f"dgk_iteration needs a real scalar block, got {bs.mussv()} (use dk_iteration)")
    if any(b.kind == "real" and b.rows > 1 for b in bs.blocks):
        raise SystemShapeError(f"dgk_iteration takes real scalar blocks of size 1 only, got {bs.mussv()}")
    cover = complex_cover(bs)
    if not cover.all_full:
        raise SystemShapeError(f"dgk_iteration supports complex full blocks and real 1x1 scalars, got {bs.mussv()}")
    P = control.ss(P)
    nz, nw = bs.m_shape
    if P.noutputs != nz + nmeas or P.ninputs != nw + ncon:
        raise SystemShapeError(f"P is {P.noutputs}x{P.ninputs} but blocks {bs.mussv()} with nmeas={nmeas}, "
                               f"ncon={ncon} need {nz + nmeas}x{nw + ncon}")
    synthesize = hinfsyn_lmi if synthesize is None else synthesize
    if fallback == "auto":
        fallback = riccati_fallback()
    synth_options = k_step_options(synthesize, synth_options)
    if start is None:
        start = dk_iteration(P, nmeas, ncon, bs, max_iter=dk_max_iter, omega=omega, final_adaptive=False,
                             synthesize=synthesize, synth_options=synth_options, fallback=fallback,
                             fit_tol=fit_tol, max_fit_order=max_fit_order)
    if start.K is None:
        return DGKResult(K=None, mu_peak=np.nan, mu_peak_lower=np.nan, certified_bound=np.nan, certificate=None,
                         mu=None, cover=start, cover_mu_peak=np.nan, cover_mu_peak_lower=np.nan, iterations=(),
                         best_iteration=-1,
                         status=SYNTHESIS_FAILED, reason=f"complex-cover D-K start: {start.reason}",
                         wall_time_s=time.perf_counter() - t0, cpu_time_s=time.process_time() - c0)
    omega = np.asarray(start.mu.omega if omega is None else omega, float)
    N0 = lft_lower(P, start.K, nmeas, ncon)
    res0 = mu_bounds(N0, bs, omega, adaptive=False)
    best = (float(res0.peak_upper), start.K, -1, res0, N0)
    cover_peak = best[0]
    channels = [sl.start for b, sl in zip(bs.blocks, bs.m_row_slices()) if b.kind == "real"]
    iters = []
    warm_k = None
    # The D step starts from the fits the best controller was designed with (the complex-cover
    # D-K's, then each accepted D,G-K step's): a cold start on these loops gives order-4 fits
    # spanning nine decades (Barros: d of the unmodelled block 1e-8..40, roots 0.8..8e4 rad/s)
    # whose scaled plant neither the LMI nor SB10AD solves; warm, the fits follow the previous
    # ones, as in dk_iteration.
    warm_fits = start_fits(start)
    status, reason = MAX_ITER, f"max_iter={max_iter} D,G-K steps done"
    for k in range(int(max_iter)):
        ts, cs = time.perf_counter(), time.process_time()
        beta, Kb, _, resb, Nb = best
        om = resb.omega        # the grid with this loop's critical frequencies of the real blocks
        steps = g_step(frequency_response(Nb, om), om, cover, channels, beta, p=p, mu_mixed=resb.upper)
        shifts, Ph = [], P
        for ch, (poles, alpha, obj, obj0) in zip(channels, steps):
            for shrink in (1.0, 0.5, 0.25, 0.0):
                th = j_factor(alpha * shrink, poles) if shrink > 0 and np.any(alpha) else None
                if th is None:
                    continue
                cand = shifted_plant(Ph, ch, th, beta)
                # the loop closed through the factor's centre must be stable for the scaled
                # problem to be an H∞ problem of the same K; else a smaller G
                if is_stable(lft_lower(cand, Kb, nmeas, ncon)):
                    Ph = cand
                    shifts.append(RealShift(ch, poles, alpha * shrink, th, beta, obj, obj0))
                    break
        Nh = lft_lower(Ph, Kb, nmeas, ncon)
        res_h = mu_bounds(Nh, cover, om, adaptive=False)
        # warm D step first; when its K is not accepted, the cold one (on the two-mass spring the
        # warm step 0 gave 0.9592 against the start's 0.9459, the cold one 0.9020)
        tried = None
        for wf in ((warm_fits, None) if warm_fits is not None else (None,)):
            fits, _, _ = d_step(Nh, res_h, cover, fit_tol=fit_tol, max_fit_order=max_fit_order, warm=wf,
                                bounded=o.bounded_fits)
            Ps = scale_plant(Ph, fits, cover, nmeas, ncon)
            gamma_bound = float(hinf_norm(lft_lower(Ps, Kb, nmeas, ncon)))
            syn, label = k_step(Ps, nmeas, ncon, synthesize, synth_options, fallback, gamma_bound,
                                warm_options=warm_k)
            K = getattr(syn, "K", None)
            N, agree = None, np.nan
            if K is not None:
                K, N, agree = analysed_controller(P, K, nmeas, ncon)
            stable = bool(N is not None and is_stable(N))
            if stable:
                res = mu_bounds(N, bs, omega, adaptive=False)
                mu_pk, mu_lo = float(res.peak_upper), float(res.peak_lower)
                mu_cov = float(fast_upper_bound(frequency_response(N, omega), cover)[0].max())
            else:
                res, mu_pk, mu_lo, mu_cov = None, np.inf, np.nan, np.nan
            label = label + (" (warm D step)" if wf is not None else " (cold D step)")
            attempt = (mu_pk, fits, Ps, gamma_bound, syn, label, K, N, stable, res, mu_lo, mu_cov, agree)
            if tried is None or mu_pk < tried[0]:
                tried = attempt
            if stable and mu_pk < best[0] * (1 - improve_rtol):
                break
        mu_pk, fits, Ps, gamma_bound, syn, label, K, N, stable, res, mu_lo, mu_cov, agree = tried
        accepted = stable and mu_pk < best[0] * (1 - improve_rtol)
        iters.append(DGKIteration(
            index=k, mu_peak=mu_pk, mu_peak_lower=mu_lo, mu_peak_cover=mu_cov,
            shifted_peak=float(res_h.peak_upper), gamma=float(getattr(syn, "gamma", np.nan)),
            gamma_bound=gamma_bound, accepted=bool(accepted),
            controller_order=int(control.ss(K).nstates) if K is not None else -1,
            scaled_plant_order=int(Ps.nstates), k_step=label, synthesis_status=str(getattr(syn, "status", FAILED)),
            closed_loop_stable=stable, shifts=tuple(shifts), time_s=time.perf_counter() - ts,
            cpu_s=time.process_time() - cs, evaluation_agreement=agree, K=K))
        if callback is not None:
            callback(iters[-1])
        if not accepted:
            # no stabilising K from the scaled plant is a synthesis failure, not convergence
            status = CONVERGED if stable else SYNTHESIS_FAILED_LATER
            reason = (f"D,G-K step {k}: mixed mu peak {mu_pk:.6g} (stable: {stable}) is not below the best "
                      f"{best[0]:.6g} by more than improve_rtol={improve_rtol:g}; best: "
                      + ("the complex-cover D-K controller" if best[2] < 0 else f"D,G-K step {best[2]}"))
            break
        best = (mu_pk, K, k, res, N)
        warm_k = warm_k_options(syn, synthesize, synth_options)
        warm_fits = fits
    mu_final, Kf, kf, res_final, Nf = best
    cover_grid = (cover_peak, float(res0.peak_lower))
    if final_adaptive:
        # on mu_bounds' own grid, which starts at DC: the iteration's grid has no DC point and no
        # tail, and the certificate's constant scaling on [0, omega_1] then proved only 1.36 on
        # Barros' D,G-K loop, whose worst-case gain peaks at 0.011 rad/s (0.9470 from this grid)
        res_final = mu_bounds(Nf, bs, adaptive=True)
        rc = mu_bounds(N0, bs, res_final.omega, adaptive=False) if kf >= 0 else res_final
        cover_grid = (float(rc.peak_upper), float(rc.peak_lower))
    cert, bound = None, np.nan
    if certify:
        cert = certify_intervals(Nf, bs, res_final)
        bound = float(cert.bound) if cert.ok else np.nan
    return DGKResult(K=Kf, mu_peak=float(res_final.peak_upper), mu_peak_lower=float(res_final.peak_lower),
                     certified_bound=bound, certificate=cert, mu=res_final, cover=start,
                     cover_mu_peak=cover_grid[0], cover_mu_peak_lower=cover_grid[1], iterations=tuple(iters),
                     best_iteration=int(kf),
                     status=status, reason=reason, wall_time_s=time.perf_counter() - t0,
                     cpu_time_s=time.process_time() - c0)
