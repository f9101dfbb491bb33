r"""μ-synthesis by D-K iteration: fitted D-scales and the iteration itself.

The robust-performance problem ``μ_Δ(F_l(P, K)(jω)) < 1 ∀ω`` is approached by
alternating two convex-ish steps (Doyle 1985; Skogestad & Postlethwaite 2006,
§8.12):

.. math::

    \text{K step:}\quad K_k = \arg\min_K \bigl\| D_k(s)\, F_l(P, K)\, D_k(s)^{-1} \bigr\|_\infty,
    \qquad
    \text{D step:}\quad d_{i}(ω) = \arg\min_{d} \bar σ\bigl(D(ω) N_k(jω) D(ω)^{-1}\bigr),

with ``N_k = F_l(P, K_k)`` the *unscaled* closed loop and ``D = diag(d_i I)``
commuting with the structure (one scalar per full block, the last one fixed
to ``d = 1``: ``D`` and ``αD`` give the same bound, so the normalisation
removes the redundant degree of freedom).  The per-frequency ``d_i(ω)`` come
from :func:`workbench.mu.mu_bounds`; each is fitted by a stable,
minimum-phase ``d_i(s)`` (:func:`fit_dscale`) whose poles and zeros are kept
inside the frequency range of the data (one decade either side), so the
scaled plant ``diag(D_L, I) P diag(D_R^{-1}, I)`` has no poles far outside the
plant's own bandwidth - a fit root at 5e14 rad/s is what made the K step's
LMI fail on the paper's plant.

Every K step is judged on the unscaled loop, independently of the synthesis:
closed-loop stability (eigenvalues of ``F_l(P, K)``) and the μ upper *and*
certified lower bound of :func:`workbench.mu.mu_bounds`.  The iteration keeps
the best such controller and stops when μ stops improving.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from typing import Callable

import numpy as np

from workbench.errors import SystemShapeError
from workbench.analysis.mu import MuResult, _default_grid, _indicators, as_block_structure, frequency_response, mu_bounds

__all__ = ["DScaleFit", "fit_dscale", "DKIteration", "DKResult", "dk_iteration"]

#: Fitted poles and zeros stay within [ω_min / ROOT_RANGE, ω_max · ROOT_RANGE]
#: of the data's frequencies (the data says nothing about d beyond its grid).
ROOT_RANGE = 10.0


# ---------------------------------------------------------------------------
# D-scale fitting
# ---------------------------------------------------------------------------
@dataclass(frozen=True)
class DScaleFit:
    r"""A stable, minimum-phase magnitude fit of a D-scale.

    Attributes
    ----------
    tf : control.StateSpace
        ``d(s) = k Π (s + z_i) / Π (s + p_i)`` with all ``z_i, p_i > 0``
        (stable and minimum phase by construction, so ``1/d(s)`` is stable).
    inverse : control.StateSpace
        ``1/d(s)``.
    order : int
    gain : float
    zeros, poles : ndarray
        ``-z_i`` and ``-p_i`` (the roots, all in the open left half plane).
    max_log_error : float
        ``max_ω |log|d(jω)| − log d_ω|`` over the fitted points.
    weighted_max_log_error : float
        ``max_ω w_ω |log|d(jω)| − log d_ω|`` with the weights normalised to
        ``max w = 1`` (equal to ``max_log_error`` without weights); the
        quantity the automatic order selection compares with ``log(1+tol)``.
    tol : float
        The relative magnitude tolerance the fit was asked for (``nan`` for
        the fits of :func:`dk_iteration`, which are judged by their effect on
        σ̄ instead: ``DKIteration.fit_error``).
    within_tol : bool
        ``weighted_max_log_error ≤ log(1 + tol)``.
    orders_tried : tuple of (order, weighted_max_log_error)
    theta : ndarray
        ``[log k, log z_1.., log p_1..]`` (a warm start for the next fit).
    """

    tf: object
    inverse: object
    order: int
    gain: float
    zeros: np.ndarray
    poles: np.ndarray
    max_log_error: float
    orders_tried: tuple
    weighted_max_log_error: float = np.nan
    tol: float = np.nan
    within_tol: bool = False
    theta: np.ndarray = field(default_factory=lambda: np.zeros(1))

    def magnitude(self, omega) -> np.ndarray:
        """|d(jω)| of the fitted scale."""
        return np.exp(_log_model(np.asarray(omega, float), self.theta, self.order))


def _log_model(w, th, n):
    r"""``log|d(jω)| = θ_0 + ½ Σ log(ω² + e^{2θ_z}) − ½ Σ log(ω² + e^{2θ_p})``."""
    w2 = np.asarray(w, float) ** 2
    out = np.full(w2.shape, float(th[0]))
    if n:
        z2 = np.exp(2 * np.asarray(th[1:1 + n]))
        p2 = np.exp(2 * np.asarray(th[1 + n:1 + 2 * n]))
        out = out + 0.5 * (np.log(w2[..., None] + z2).sum(-1) - np.log(w2[..., None] + p2).sum(-1))
    return out


def _zp_ss(gain, zs, ps):
    """State space of k Π(s+z)/Π(s+p) as a cascade of first-order sections."""
    import control
    n = len(zs)
    if n == 0:
        return control.ss([], [], [], [[gain]])
    # section i: x_i' = -p_i x_i + u_i, y_i = (z_i - p_i) x_i + u_i, u_{i+1} = y_i
    A = np.zeros((n, n))
    B = np.zeros((n, 1))
    C = np.zeros((1, n))
    row_c = np.zeros(n)       # y_i as a function of the states
    feed = 1.0                # y_i's direct term in u_1
    for i, (z, p) in enumerate(zip(zs, ps)):
        A[i, :] = row_c
        A[i, i] = -p
        B[i, 0] = feed
        row_c = row_c.copy()
        row_c[i] += (z - p)
    C[0, :] = gain * row_c
    return control.ss(A, B, C, [[gain * feed]])


def _root_bounds(w, root_range):
    lo = np.log(w.min() / root_range)
    hi = np.log(w.max() * root_range)
    return lo, hi


def _fit_order(w, logd, n, rng, wts, *, n_starts=4, warm=None, root_range=ROOT_RANGE):
    """Weighted near-minimax fit of log d by an order-n real-root model."""
    from scipy.optimize import least_squares, minimize_scalar
    if n == 0:
        if np.all(wts == wts[0]):
            k = 0.5 * (logd.max() + logd.min())
        else:
            k = minimize_scalar(lambda c: np.max(wts * np.abs(logd - c)),
                                bounds=(logd.min(), logd.max()), method="bounded").x
        th = np.array([k])
        return th, float(np.max(wts * np.abs(logd - k)))
    lo, hi = _root_bounds(w, root_range)
    lw = np.log(w)
    a, b = lw.min(), lw.max()
    lb = np.r_[-np.inf, np.full(2 * n, lo)]
    ub = np.r_[np.inf, np.full(2 * n, hi)]

    def resid(th, extra=1.0):
        return extra * wts * (_log_model(w, th, n) - logd)

    def jac(th, extra=1.0):
        return (extra * wts)[:, None] * _dlogd(w, th, n)

    base = np.linspace(a, b, n + 2)[1:-1]
    starts = [np.r_[0.0, base - 0.5, base + 0.5], np.r_[0.0, base + 0.5, base - 0.5]]
    if warm is not None and len(warm) == 2 * n + 1:
        starts.insert(0, np.asarray(warm, float).copy())
    for _ in range(n_starts):
        starts.append(np.r_[0.0, rng.uniform(a, b, n), rng.uniform(a, b, n)])
    best = (None, np.inf)
    for th0 in starts:
        th0 = th0.copy()
        th0[1:] = np.clip(th0[1:], lo + 1e-9, hi - 1e-9)
        th0[0] += np.average(logd - _log_model(w, th0, n), weights=wts)
        sol = least_squares(resid, th0, jac=jac, bounds=(lb, ub), method="trf", max_nfev=100 * (2 * n + 1))
        th = sol.x
        err = np.max(np.abs(resid(th)))
        # a Chebyshev-like polish: reweight the largest residuals
        for _ in range(3):
            r = resid(th)
            rw = 1.0 + 4.0 * (np.abs(r) / max(np.abs(r).max(), 1e-300)) ** 2
            sol = least_squares(resid, th, jac=jac, args=(rw,), bounds=(lb, ub), method="trf",
                                max_nfev=50 * (2 * n + 1))
            e2 = np.max(np.abs(resid(sol.x)))
            if e2 < err:
                th, err = sol.x, e2
        if err < best[1]:
            best = (th, float(err))
    return best


def _fit_from_theta(th, n, *, w, logd, wts, tol, tried):
    gain = float(np.exp(th[0]))
    zs = np.exp(th[1:1 + n]) if n else np.zeros(0)
    ps = np.exp(th[1 + n:1 + 2 * n]) if n else np.zeros(0)
    ok = np.isfinite(logd)
    e = np.abs(_log_model(w, th, n) - logd)[ok]
    err = float(e.max()) if e.size else np.nan
    werr = float(np.max(wts[ok] * e)) if e.size else np.nan
    return DScaleFit(tf=_zp_ss(gain, zs, ps), inverse=_zp_ss(1.0 / gain, ps, zs), order=n, gain=gain,
                     zeros=-zs, poles=-ps, max_log_error=err, orders_tried=tuple(tried),
                     weighted_max_log_error=werr, tol=float(tol), within_tol=bool(werr <= np.log1p(tol)),
                     theta=np.asarray(th, float).copy())


def fit_dscale(omega, d, order=None, *, tol: float = 0.05, max_order: int = 4, seed: int = 0,
               weights=None, warm=None, root_range: float = ROOT_RANGE) -> DScaleFit:
    r"""Fit a positive D-scale ``d(ω)`` by a stable minimum-phase transfer function.

    Parameters
    ----------
    omega : (n,) array, rad/s (positive)
    d : (n,) array of positive magnitudes
    order : int, optional
        Fixed order; default: the smallest order ``0..max_order`` with
        ``max_ω w_ω |log|d_fit(jω)| − log d_ω| ≤ log(1 + tol)`` (else the best
        one tried).
    tol : float
        Relative magnitude tolerance of the automatic order selection.
    max_order : int
    seed : int
        Seed of the random restarts (the fit is deterministic for a seed).
    weights : (n,) array, optional
        Non-negative weights ``w_ω`` (normalised to ``max w = 1``); default 1.
        :func:`dk_iteration` weights by ``(μ̄(ω)/μ̄_peak)²``: d matters where μ
        is near its peak, hardly where it is small.
    warm : array, optional
        ``DScaleFit.theta`` of a previous fit, tried first as a start.
    root_range : float
        Poles and zeros are constrained to
        ``[ω_min / root_range, ω_max · root_range]``.

    Returns
    -------
    DScaleFit

    Notes
    -----
    The model

    .. math:: \log|d(jω)| = \log k + ½ Σ_i \log(ω² + z_i²) − ½ Σ_i \log(ω² + p_i²),
              \qquad z_i, p_i > 0,

    is fitted in weighted least squares (bounded trust-region reflective on
    ``log z_i, log p_i``, from interlaced, warm and random starts), then
    polished towards a minimax fit by reweighting the largest residuals.
    Only real poles and zeros are used; the phase of d(jω) is irrelevant
    because ``D M D^{-1}`` only needs ``|d|`` at each frequency and any
    minimum-phase d with that magnitude yields a stable ``D^{-1}``.
    """
    omega = np.asarray(omega, float).ravel()
    d = np.asarray(d, float).ravel()
    if omega.shape != d.shape or omega.size == 0:
        raise SystemShapeError(f"omega and d must be equal-length 1-D arrays, got {omega.shape} and {d.shape}")
    if weights is None:
        weights = np.ones_like(omega)
    weights = np.asarray(weights, float).ravel()
    if weights.shape != omega.shape or np.any(~np.isfinite(weights)) or np.any(weights < 0):
        raise SystemShapeError(f"weights must be {omega.shape[0]} finite non-negative numbers, "
                               f"got shape {weights.shape}")
    if not (np.isfinite(tol) and tol > 0):
        raise SystemShapeError(f"tol must be a positive number, got {tol!r}")
    if not (np.isfinite(root_range) and root_range >= 1):
        raise SystemShapeError(f"root_range must be a number >= 1, got {root_range!r}")
    ok = np.isfinite(d) & (d > 0) & np.isfinite(omega) & (omega > 0) & (weights > 0)
    if ok.sum() < 1:
        raise SystemShapeError("fit_dscale needs at least one positive, finite d at a positive frequency "
                               "with a positive weight")
    w, logd, wts = omega[ok], np.log(d[ok]), weights[ok] / weights[ok].max()
    rng = np.random.default_rng(seed)
    lim = np.log1p(tol)
    orders = [int(order)] if order is not None else list(range(0, int(max_order) + 1))
    tried = []
    chosen = None
    for n in orders:
        if n < 0:
            raise SystemShapeError(f"fit order must be >= 0, got {n}")
        th, err = _fit_order(w, logd, n, rng, wts, warm=warm, root_range=root_range)
        tried.append((n, err))
        if chosen is None or err < chosen[2] - 1e-12:
            chosen = (n, th, err)
        if order is None and err <= lim:
            chosen = (n, th, err)
            break
    n, th, _ = chosen
    return _fit_from_theta(th, n, w=w, logd=logd, wts=wts, tol=tol, tried=tried)


# ---------------------------------------------------------------------------
# D-K iteration: results
# ---------------------------------------------------------------------------
@dataclass(frozen=True)
class DKIteration:
    r"""One D-K step: the controller for the scaled plant and its verification.

    Attributes
    ----------
    index : int
    gamma : float
        ``‖F_l(D P D^{-1}, K)‖_∞`` of the K step, recomputed by the synthesis
        routine's own verification (scaled closed loop).
    gamma_bound : float
        ``‖F_l(D P D^{-1}, K_{best})‖_∞`` of the controller the D-scales were
        fitted to: the K step's optimum cannot exceed it (``nan`` for the
        first step, whose D is 1).
    mu_peak : float
        Peak μ upper bound of the *unscaled* closed loop ``F_l(P, K)`` on the
        DK grid (``inf`` if that loop is unstable, ``nan`` if no K).
    mu_peak_lower : float
        Peak certified μ lower bound of the same loop.
    controller_order : int
        ``-1`` if no controller.
    fit_orders : tuple of int
        Orders of the D-scale fits of this step's scaled plant (last block 0).
    fit_peak : float
        ``max_ω σ̄(D_fit N D_fit^{-1})`` on the grid for the controller the
        fits were made for (``nan`` for the first step).
    fit_error : float
        ``max_ω (σ̄(D_fit N D_fit^{-1}) − μ̄(ω)) / μ̄_peak`` of those fits: how
        far the fitted scales are from the optimal ones, in units of the peak.
    scaled_plant_order : int
    synthesis_status : str
        Status of the K step that produced ``K`` (after any fallback).
    k_step : str
        Which synthesis produced ``K`` (``"hinfsyn_lmi"``, or
        ``"hinfsyn_riccati (fallback: hinfsyn_lmi solver_error)"``, ...).
    closed_loop_stable : bool
        ``F_l(P, K)`` internally stable (eigenvalues, :func:`workbench.norms.is_stable`).
    verified : bool
        Stable unscaled loop whose μ bounds were recomputed (upper ≥ lower is
        asserted by :func:`workbench.mu.mu_bounds`).
    time_s : float
        Wall time of the step (K step and verification; the D fit before it
        is in the previous step's ``dstep_time_s``).
    dstep_time_s : float
        Wall time of the D step that followed this K step (0 if none).
    K : control.StateSpace or None
        This step's controller (not shown in the repr).
    fits : tuple of DScaleFit or None
        The D-scale fits of this step's scaled plant (``None`` for d = 1).
    """

    index: int
    gamma: float
    mu_peak: float
    mu_peak_lower: float
    controller_order: int
    fit_orders: tuple
    synthesis_status: str
    gamma_bound: float = np.nan
    fit_peak: float = np.nan
    fit_error: float = np.nan
    scaled_plant_order: int = -1
    k_step: str = ""
    closed_loop_stable: bool = False
    verified: bool = False
    time_s: float = 0.0
    dstep_time_s: float = 0.0
    K: object = field(default=None, repr=False, compare=False)
    fits: tuple = field(default=(), repr=False, compare=False)


@dataclass(frozen=True)
class DKResult:
    """Outcome of :func:`dk_iteration`.

    Attributes
    ----------
    K : control.StateSpace or None
        Best verified controller (smallest μ upper-bound peak on the DK grid).
    mu_peak, mu_peak_lower : float
        μ upper / certified lower peak of the best closed loop on the final
        (adaptive, unless ``final_adaptive=False``) grid.
    mu : MuResult or None
        μ analysis of the best closed loop.
    iterations : tuple of DKIteration
    best_iteration : int
    status : str
        ``"converged"`` (μ stopped improving), ``"max_iter"``,
        ``"synthesis_failed"`` (the first K step gave no stabilising
        controller: K is None), ``"synthesis_failed_later"`` (a later K step
        gave none; K is the best one so far).
    reason : str
        Why the iteration stopped, in words.
    wall_time_s, cpu_time_s : float
    """

    K: object
    mu_peak: float
    mu: MuResult | None
    iterations: tuple
    best_iteration: int
    status: str
    wall_time_s: float
    mu_peak_lower: float = np.nan
    reason: str = ""
    cpu_time_s: float = np.nan

    @property
    def ok(self) -> bool:
        return self.K is not None

    @property
    def controller_order(self) -> int:
        return int(self.K.nstates) if self.K is not None else -1


# ---------------------------------------------------------------------------
# D step
# ---------------------------------------------------------------------------
def _scaled_peaks(Ms, thetas, orders, omega, Prow, Pcol):
    """σ̄(D_fit M D_fit^{-1}) per frequency for fits ``thetas`` (last block d = 1)."""
    mags = np.ones((omega.size, len(thetas) + 1))
    for i, (th, n) in enumerate(zip(thetas, orders)):
        mags[:, i] = np.exp(_log_model(omega, th, n))
    A = (mags @ Prow.T)[:, :, None] * Ms / (mags @ Pcol.T)[:, None, :]
    return np.linalg.norm(A, 2, axis=(1, 2))


#: Weight of the penalty on σ̄(D_fit N D_fit^{-1}) above the current μ peak.
HINGE_WEIGHT = 30.0


def _fit_error(s, mu_up, peak):
    r"""``max_ω (μ̄(ω)/μ̄_peak) (σ̄(D_fit M D_fit^{-1}) − μ̄(ω)) / μ̄_peak``: how far
    the fitted scaling lifts σ̄ above its per-frequency optimum, relative to
    the peak and weighted by how close μ̄(ω) is to it (where μ̄ is small the
    scaling hardly matters to the K step)."""
    return float(np.max((mu_up / peak) * (s - mu_up) / peak))


def _dlogd(w, th, n):
    r"""``∂ log|d(jω)| / ∂θ`` (rows: frequencies): ``1``, ``z²/(ω²+z²)``, ``−p²/(ω²+p²)``."""
    w2 = (np.asarray(w, float) ** 2)[:, None]
    cols = [np.ones((w2.shape[0], 1))]
    if n:
        z2 = np.exp(2 * np.asarray(th[1:1 + n]))
        p2 = np.exp(2 * np.asarray(th[1 + n:1 + 2 * n]))
        cols += [z2 / (w2 + z2), -p2 / (w2 + p2)]
    return np.hstack(cols)


def _joint_refine(Ms, x0, n, omega, mu_up, peak, Prow, Pcol, lo, hi, m1):
    r"""Refine all block fits together on what the K step will see.

    Minimises (bounded trust-region least squares with the analytic
    Jacobian, then two minimax reweightings) the residuals

    .. math:: r_ω = \frac{μ̄(ω)}{μ̄_{peak}} \frac{σ̄(D_θ(ω) M(ω) D_θ(ω)^{-1}) − μ̄(ω)}{μ̄_{peak}}
              \;\; ⊕ \;\; h\,\max\Bigl(0, \log\frac{σ̄(D_θ M D_θ^{-1})}{μ̄_{peak}}\Bigr)

    (``h`` = :data:`HINGE_WEIGHT`): the first keeps the scaled σ̄ close to its
    per-frequency optimum where μ is near its peak (``μ̄(ω)`` is the minimum
    over D, so ``r_ω ≳ 0``) and is insensitive to d where σ̄ does not depend
    on it; the second penalises any frequency where the fitted scaling lifts
    σ̄ above the current peak.  The gradient of σ̄ is
    ``∂σ̄/∂ log d_i = σ̄ (‖u_{1,i}‖² − ‖v_{1,i}‖²)`` (u, v the top singular
    vectors, restricted to block i's rows / columns).  Returns ``(x, fit_error)``.
    """
    from scipy.optimize import least_squares
    k = 2 * n + 1
    lb = np.concatenate([np.r_[-np.inf, np.full(2 * n, lo)]] * m1)
    ub = np.concatenate([np.r_[np.inf, np.full(2 * n, hi)]] * m1)
    x0 = np.clip(np.asarray(x0, float), lb + 1e-9 * np.isfinite(lb), ub - 1e-9 * np.isfinite(ub))
    rel = mu_up / peak
    nw = omega.size

    def split(x):
        return [x[i * k:(i + 1) * k] for i in range(m1)]

    def svd1(x):
        mags = np.ones((nw, m1 + 1))
        for i, th in enumerate(split(x)):
            mags[:, i] = np.exp(_log_model(omega, th, n))
        A = (mags @ Prow.T)[:, :, None] * Ms / (mags @ Pcol.T)[:, None, :]
        U, S, Vh = np.linalg.svd(A)
        u, v = np.abs(U[:, :, 0]) ** 2, np.abs(Vh[:, 0, :]) ** 2
        g = u @ Prow - v @ Pcol                     # ∂ log σ̄ / ∂ log d_i, (nw, m)
        return S[:, 0], g[:, :m1]

    cache = {}

    def ev(x):
        key = x.tobytes()
        if key not in cache:
            cache.clear()
            cache[key] = svd1(x)
        return cache[key]

    def resid(x, rw):
        s, _ = ev(x)
        hinge = HINGE_WEIGHT * np.maximum(0.0, np.log(np.maximum(s, 1e-300) / peak))
        return np.concatenate([rw * rel * (s - mu_up) / peak, hinge])

    def jac(x, rw):
        s, g = ev(x)
        J1 = np.zeros((nw, k * m1))
        for i, th in enumerate(split(x)):
            J1[:, i * k:(i + 1) * k] = (s * g[:, i])[:, None] * _dlogd(omega, th, n)
        J2 = HINGE_WEIGHT * (s > peak)[:, None] * J1 / np.maximum(s, 1e-300)[:, None]
        return np.vstack([(rw * rel / peak)[:, None] * J1, J2])

    best = (x0, _fit_error(ev(x0)[0], mu_up, peak))
    x = x0
    rw = np.ones(nw)
    for _ in range(3):
        sol = least_squares(resid, x, jac=jac, args=(rw,), bounds=(lb, ub), method="trf",
                            max_nfev=50 * k * m1)
        x = sol.x
        s = ev(x)[0]
        e = _fit_error(s, mu_up, peak)
        if e < best[1]:
            best = (x, e)
        r = rel * (s - mu_up) / peak
        rw = 1.0 + 4.0 * (np.abs(r) / max(np.abs(r).max(), 1e-300)) ** 2
    return best


def _augment(th, n, lo, hi):
    """Order-n parameters -> order-(n+1): a nearly cancelling pole-zero pair at
    the upper end of the root range (the fit is unchanged to first order)."""
    th = np.asarray(th, float)
    z, p = th[1:1 + n], th[1 + n:1 + 2 * n]
    at = hi - 1.0
    return np.r_[th[0], z, at + 0.05, p, at - 0.05]


def _sensitivity_weights(Ms, d, mu_up, peak, Prow, Pcol, delta=0.5, floor=1e-3):
    r"""How much each frequency's σ̄ depends on the D-scales: the weights of the
    magnitude fits that start :func:`_joint_refine`,

    .. math:: w_ω = \max_i \max_\pm \frac{σ̄(D_{i,±} M D_{i,±}^{-1}) − μ̄(ω)}{μ̄_{peak}},
              \qquad D_{i,±} = D(ω) \text{ with } d_i e^{±δ},

    normalised to ``max w = 1`` and floored at ``floor``.  Where μ is flat in
    ``d`` (an H∞-optimal loop is all-pass over a band, and the optimal ``d``
    there is arbitrary) the data carry no information and get no weight.
    """
    n, m1 = d.shape[0], d.shape[1] - 1
    logd = np.log(np.where(np.isfinite(d) & (d > 0), d, 1.0))
    sens = np.zeros(n)
    for i in range(m1):
        for sgn in (1.0, -1.0):
            ld = logd.copy()
            ld[:, i] += sgn * delta
            mags = np.exp(ld)
            A = (mags @ Prow.T)[:, :, None] * Ms / (mags @ Pcol.T)[:, None, :]
            sens = np.maximum(sens, (np.linalg.norm(A, 2, axis=(1, 2)) - mu_up) / peak)
    w = np.maximum(sens, 0.0)
    w = w / w.max() if w.max() > 0 else np.ones(n)
    return np.maximum(w, floor)


def _d_step(N, res, bs, *, fit_order, fit_tol, max_fit_order, warm, root_range):
    r"""Fit every block's D-scale (last block d = 1) for the loop ``N``.

    For each order ``n`` (a common order for all blocks) the fits are started
    from the per-block weighted magnitude fits (:func:`fit_dscale`, weights
    :func:`_sensitivity_weights`), from the order-(n−1) result with an added pole-zero
    pair, and from the previous D step's fits, and refined jointly
    (:func:`_joint_refine`).  With automatic order: the smallest ``n`` whose
    fit error ``max_ω (σ̄(D_fit N D_fit^{-1}) − μ̄(ω)) / μ̄_peak ≤ fit_tol``,
    else the order with the smallest error.  Returns ``(fits, grid_peak)``.
    """
    omega = res.omega
    m = len(bs.blocks)
    m1 = m - 1
    Ms = frequency_response(N, omega)
    Prow, Pcol = _indicators(bs)
    peak = res.peak_upper
    mu_up = res.upper
    d = res.d_scales
    wts = _sensitivity_weights(Ms, d, mu_up, peak, Prow, Pcol)
    lo, hi = _root_bounds(omega, root_range)
    orders = [int(fit_order)] if fit_order is not None else list(range(0, int(max_fit_order) + 1))
    best = None
    prev = None
    for n in orders:
        mag = [fit_dscale(omega, d[:, i], order=n, weights=wts, root_range=root_range) for i in range(m1)]
        starts = [np.concatenate([f.theta for f in mag])]
        if prev is not None and prev[1] == n - 1:
            k0 = 2 * prev[1] + 1
            starts.append(np.concatenate([_augment(prev[0][i * k0:(i + 1) * k0], prev[1], lo, hi)
                                          for i in range(m1)]))
        if warm is not None and all(f is not None and f.order == n for f in warm[:m1]):
            starts.append(np.concatenate([f.theta for f in warm[:m1]]))
        cand = [_joint_refine(Ms, x0, n, omega, mu_up, peak, Prow, Pcol, lo, hi, m1) for x0 in starts]
        x, err = min(cand, key=lambda c: c[1])
        prev = (x, n)
        k = 2 * n + 1
        fits = [_fit_from_theta(x[i * k:(i + 1) * k], n, w=omega, logd=np.log(d[:, i]), wts=wts,
                                tol=np.nan, tried=mag[i].orders_tried) for i in range(m1)] + [None]
        pk = float(_scaled_peaks(Ms, [f.theta for f in fits[:m1]], [n] * m1, omega, Prow, Pcol).max())
        if best is None or err < best[2] - 1e-6:
            best = (fits, pk, err)
        if err <= fit_tol:
            return fits, pk, err
    return best


def _scale_plant(P, fits, bs, nmeas, ncon):
    r"""``diag(D_L, I) P diag(D_R^{-1}, I)`` on the exogenous channels; fits[i] is None for d_i = 1.

    ``D_L = diag(d_i I_{c_i})`` scales the outputs ``z`` (M's rows),
    ``D_R = diag(d_i I_{r_i})`` the inputs ``w`` (M's columns).
    """
    import control
    one = control.ss([], [], [], [[1.0]])
    left, right = [], []
    for b, f in zip(bs.blocks, fits):
        left += [f.tf if f is not None else one] * b.cols
        right += [f.inverse if f is not None else one] * b.rows
    left += [one] * nmeas
    right += [one] * ncon
    DL = control.append(*left)
    DR = control.append(*right)
    return DL * control.ss(P) * DR


# ---------------------------------------------------------------------------
# K step
# ---------------------------------------------------------------------------
def _name(fn) -> str:
    return getattr(fn, "__name__", repr(fn))


def _riccati_fallback():
    try:
        import slycot  # noqa: F401
    except ImportError:
        return None
    from workbench.synthesis.strategy import hinfsyn_riccati
    return hinfsyn_riccati


def _weak(syn, gamma_bound) -> bool:
    """No verified K, or a γ above what the previous K already attains on this scaled plant."""
    g = float(getattr(syn, "gamma", np.nan))
    return (getattr(syn, "K", None) is None or not getattr(syn, "ok", False)
            or (np.isfinite(gamma_bound) and not g <= 1.02 * gamma_bound))


def _better(alt, syn) -> bool:
    """``alt`` is preferable to ``syn``: it has a K where syn has none, is verified where
    syn is not, or (equally verified) has the smaller γ."""
    ga, g = float(getattr(alt, "gamma", np.nan)), float(getattr(syn, "gamma", np.nan))
    if getattr(alt, "K", None) is None or not np.isfinite(ga):
        return False
    if getattr(syn, "K", None) is None or not np.isfinite(g):
        return True
    if bool(getattr(alt, "ok", False)) != bool(getattr(syn, "ok", False)):
        return bool(getattr(alt, "ok", False))
    return ga < g


def _failed(syn) -> bool:
    """No stabilising K at all (solver failure, or a K the synthesis found destabilising)."""
    return getattr(syn, "K", None) is None or not np.isfinite(float(getattr(syn, "gamma", np.nan)))


def _k_step(Ps, nmeas, ncon, synthesize, synth_options, fallback, gamma_bound, warm_options=None):
    """The K step, cheapest verified route first.

    ``synthesize`` with ``warm_options`` (the previous step's realization and
    frequency scale) if given, else with the plain options.  If that result is
    weak (:func:`_weak`): when it is a stabilising K with too large a γ, the
    full realization search of ``synthesize`` (a better-conditioned
    realization or frequency scale usually fixes that, as on S&P p.325), then
    ``fallback``; when the solve failed outright (no stabilising K: a
    numerical failure that other realizations of the same LMI rarely rescue,
    as on the scaled paper plant), ``fallback`` first and the full search
    only if the fallback is weak too.  The best result is kept; ``label``
    names the route."""
    label = _name(synthesize)
    syn = synthesize(Ps, nmeas, ncon, **{**synth_options, **(warm_options or {})})
    if not _weak(syn, gamma_bound):
        return syn, label

    def describe(r):
        return f"{getattr(r, 'status', '?')}, gamma {float(getattr(r, 'gamma', np.nan)):.4g}"

    first = describe(syn)
    routes = []
    if warm_options is not None:
        routes.append(("full", lambda: synthesize(Ps, nmeas, ncon, **synth_options)))
    if fallback is not None and fallback is not synthesize:
        routes.append(("fallback", lambda: fallback(Ps, nmeas, ncon)))
    if _failed(syn):
        routes.sort(key=lambda r: r[0] != "fallback")
    for kind, run in routes:
        alt = run()
        if _better(alt, syn):
            syn = alt
            if kind == "full":
                label = f"{_name(synthesize)} (full realization search; the warm start gave {first})"
            else:
                label = f"{_name(fallback)} (fallback: {_name(synthesize)} gave {first})"
        if not _weak(syn, gamma_bound):
            break
    return syn, label


def _warm_k_options(syn, synthesize, synth_options):
    """``{omega0, realizations}`` of a verified ``hinfsyn_lmi`` result, for the next K step."""
    from workbench.synthesis.strategy import hinfsyn_lmi
    prec = getattr(syn, "preconditioning", None) or {}
    if (synthesize is not hinfsyn_lmi or not getattr(syn, "ok", False) or "omega0" in synth_options
            or "realizations" in synth_options or "realization" not in prec or "omega0" not in prec):
        return None
    return {"omega0": float(prec["omega0"]), "realizations": [(prec["realization"], 1.0)]}


# ---------------------------------------------------------------------------
# The iteration
# ---------------------------------------------------------------------------
def dk_iteration(P, nmeas: int, ncon: int, blocks, *, max_iter: int = 6, fit_order=None, omega=None,
                 fit_tol: float = 0.01, max_fit_order: int = 4, improve_rtol: float = 1e-3,
                 synthesize: Callable | None = None, synth_options: dict | None = None,
                 fallback="auto", final_adaptive: bool = True, accept_unverified: bool = True,
                 root_range: float = ROOT_RANGE, callback: Callable | None = None,
                 warm_k_step: bool = True) -> DKResult:
    r"""μ-synthesis by D-K iteration.

    Parameters
    ----------
    P : control.StateSpace
        Generalized plant; inputs ``[w; u]``, outputs ``[z; y]`` with the last
        ``ncon`` inputs controls and the last ``nmeas`` outputs measurements;
        the exogenous part is ``Σc × Σr`` for ``blocks``.
    nmeas, ncon : int
    blocks : BlockStructure or mussv list
        Uncertainty + performance structure of the exogenous channels
        (complex full blocks; the last block's scale is fixed to 1).
    max_iter : int
        Maximum number of K steps (the first one is the plain H∞ design).
    fit_order : None or int
        D-scale fit order (None: automatic, the smallest common order whose
        fitted scalings have ``max_ω (σ̄(D_fit N D_fit^{-1}) − μ̄(ω)) / μ̄_peak
        ≤ fit_tol``, up to ``max_fit_order``; else the order with the smallest
        such error).
    fit_tol : float
        Fit tolerance, a fraction of the μ peak (default 0.01).
    omega : array, optional
        Frequency grid of the D steps (default: from P's poles and zeros).
    improve_rtol : float
        Stop when the μ peak decreases by less than this (relative).
    synthesize : callable, optional
        ``synthesize(P, nmeas, ncon, **synth_options)`` returning an object
        with ``.K``, ``.gamma``, ``.ok``, ``.status``; default
        :func:`workbench.hinf.hinfsyn_lmi`.
    fallback : "auto", None or callable
        K step tried when the primary one returns no verified controller, or a
        γ above ``1.02 ×`` the bound the previous controller attains on the
        scaled plant.  ``"auto"``: :func:`workbench.hinf.hinfsyn_riccati` when
        slycot is installed; recorded in ``DKIteration.k_step``.
    final_adaptive : bool
        Re-analyse the best loop on an adaptive grid (the reported ``mu_peak``).
    accept_unverified : bool
        Use a returned K even when the synthesis did not verify its own γ
        certificate (``ok`` False); the K is still judged by closed-loop
        stability and μ of the unscaled loop.
    root_range : float
        D-scale poles/zeros stay within ``[ω_min/root_range, ω_max·root_range]``.
    warm_k_step : bool
        With the default :func:`workbench.hinf.hinfsyn_lmi`: start each K step
        from the realization and frequency scale ``omega0`` of the previous
        verified one (the D-scales barely move the plant's bandwidth), and
        repeat the full realization search only when that result is weak
        (no verified K, or γ above ``1.02 × γ_bound``).  Saves the LMI
        solves of the realizations tried in vain.
    callback : callable, optional
        ``callback(iteration)`` with each :class:`DKIteration` as it is
        recorded (progress reporting; its return value is ignored).

    Returns
    -------
    DKResult

    Notes
    -----
    K step: ``K_k = argmin ‖F_l(D_k P D_k^{-1}, K)‖_∞``.  D step: the
    per-frequency optimal ``d_i(ω)`` of :func:`mu_bounds` for the best loop so
    far (the last block normalised to 1), fitted by :func:`fit_dscale` with
    weights ``(μ̄(ω)/μ̄_peak)²`` and refined jointly so that
    ``σ̄(D_fit N D_fit^{-1})`` stays close to ``μ̄(ω)``; absorbed as
    ``P ← diag(D_L, I) P diag(D_R^{-1}, I)``.  Since the previous K is
    feasible for the new K step, ``γ_k ≤ ‖F_l(D_k P D_k^{-1}, K_{k-1})‖_∞ =
    γ_bound``, which is checked.  μ is always evaluated on the unscaled
    closed loop ``F_l(P, K)`` (upper and certified lower bound).
    """
    import control
    from workbench.lti.norms import hinf_norm, is_stable, lft_lower
    t0, c0 = time.perf_counter(), time.process_time()
    bs = as_block_structure(blocks)
    if not bs.all_full:
        raise SystemShapeError("dk_iteration supports complex full (and 1x1 scalar) blocks only, got "
                               f"{bs.mussv()}")
    P = control.ss(P)
    nz, nw = bs.m_shape
    if P.noutputs != nz + nmeas or P.ninputs != nw + ncon:
        raise SystemShapeError(f"P is {P.noutputs}x{P.ninputs} but blocks {bs.mussv()} with nmeas={nmeas}, "
                               f"ncon={ncon} need {nz + nmeas}x{nw + ncon}")
    if int(max_iter) < 1:
        raise SystemShapeError(f"max_iter must be >= 1, got {max_iter!r}")
    if synthesize is None:
        from workbench.synthesis.strategy import hinfsyn_lmi as synthesize
    if fallback == "auto":
        fallback = _riccati_fallback()
    elif fallback is not None and not callable(fallback):
        raise SystemShapeError(f"fallback must be 'auto', None or a callable, got {fallback!r}")
    synth_options = dict(synth_options or {})
    omega = _default_grid(P, 80) if omega is None else np.asarray(omega, float)
    m = len(bs.blocks)
    Ps, fits = P, [None] * m
    gamma_bound, fit_peak, fit_err = np.nan, np.nan, np.nan
    warm_k = None
    iters = []
    best = None            # (mu, K, index, MuResult, N, fits)
    status, reason = "max_iter", f"max_iter={max_iter} K steps done"
    for k in range(int(max_iter)):
        ts = time.perf_counter()
        syn, label = _k_step(Ps, nmeas, ncon, synthesize, synth_options, fallback, gamma_bound,
                             warm_options=warm_k)
        K = getattr(syn, "K", None)
        orders = tuple(f.order if f is not None else 0 for f in fits)
        common = dict(fit_orders=orders, gamma_bound=float(gamma_bound), fit_peak=float(fit_peak),
                      fit_error=float(fit_err),
                      scaled_plant_order=int(Ps.nstates), k_step=label, K=K, fits=tuple(fits),
                      synthesis_status=str(getattr(syn, "status", "failed")))
        usable = K is not None and (getattr(syn, "ok", False) or accept_unverified)
        N = lft_lower(P, K, nmeas, ncon) if usable else None
        stable = bool(N is not None and is_stable(N))
        if not stable:
            iters.append(DKIteration(k, float(getattr(syn, "gamma", np.nan)), np.inf if usable else np.nan,
                                     np.nan, int(control.ss(K).nstates) if K is not None else -1,
                                     closed_loop_stable=False, verified=False,
                                     time_s=time.perf_counter() - ts, **common))
            if callback is not None:
                callback(iters[-1])
            status = "synthesis_failed" if best is None else "synthesis_failed_later"
            reason = (f"K step {k} ({label}) gave no stabilising controller: status "
                      f"{common['synthesis_status']}" + (f" ({getattr(syn, 'reason', '')})"
                                                         if getattr(syn, "reason", "") else ""))
            break
        res = mu_bounds(N, bs, omega, adaptive=False)
        mu_pk, mu_lo = float(res.peak_upper), float(res.peak_lower)
        iters.append(DKIteration(k, float(syn.gamma), mu_pk, mu_lo, int(control.ss(K).nstates),
                                 closed_loop_stable=True, verified=True, time_s=time.perf_counter() - ts,
                                 **common))
        if callback is not None:
            callback(iters[-1])
        warm_k = _warm_k_options(syn, synthesize, synth_options) if warm_k_step else None
        improved = best is None or mu_pk < best[0] * (1 - improve_rtol)
        prev_best = best
        if best is None or mu_pk < best[0]:
            best = (mu_pk, K, k, res, N, fits)
        if not improved:
            status = "converged"
            reason = (f"mu peak {mu_pk:.6g} of K step {k} is not below the previous best {prev_best[0]:.6g} "
                      f"(iteration {prev_best[2]}) by more than improve_rtol={improve_rtol:g}; best: iteration "
                      f"{best[2]}, {best[0]:.6g}")
            break
        if k == int(max_iter) - 1:
            break
        # D step from the best loop so far (it is the current one: it improved)
        td = time.perf_counter()
        fits, fit_peak, fit_err = _d_step(N, res, bs, fit_order=fit_order, fit_tol=fit_tol,
                                          max_fit_order=max_fit_order, warm=best[5] if k > 0 else None,
                                          root_range=root_range)
        Ps = _scale_plant(P, fits, bs, nmeas, ncon)
        gamma_bound = float(hinf_norm(lft_lower(Ps, K, nmeas, ncon)))
        iters[-1] = replace(iters[-1], dstep_time_s=time.perf_counter() - td)
    if best is None:
        return DKResult(K=None, mu_peak=np.nan, mu=None, iterations=tuple(iters), best_iteration=-1,
                        status=status, reason=reason, wall_time_s=time.perf_counter() - t0,
                        cpu_time_s=time.process_time() - c0)
    mu_final, Kb, kb, res_final, Nb, _ = best
    if final_adaptive:
        res_final = mu_bounds(Nb, bs, omega, adaptive=True)
    return DKResult(K=Kb, mu_peak=float(res_final.peak_upper), mu_peak_lower=float(res_final.peak_lower),
                    mu=res_final, iterations=tuple(iters), best_iteration=int(kb), status=status, reason=reason,
                    wall_time_s=time.perf_counter() - t0, cpu_time_s=time.process_time() - c0)
