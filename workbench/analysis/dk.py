r"""μ-synthesis by D-K iteration.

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
from :func:`workbench.analysis.mu.mu_bounds`; their stable minimum-phase fits
and the D step are :mod:`workbench.analysis.dscale`.

Every K step is judged on the unscaled loop, independently of the synthesis:
closed-loop stability (eigenvalues of ``F_l(P, K)``) and the μ upper *and*
certified lower bound of :func:`workbench.analysis.mu.mu_bounds`.  The iteration keeps
the best such controller and stops when μ stops improving.
"""

from __future__ import annotations

import time
import dataclasses
from dataclasses import dataclass, field, replace
from typing import Any, Callable

import control
import numpy as np

from workbench.analysis.blocks import Block, BlockStructure, as_block_structure
from workbench.analysis.dscale import ROOT_RANGE, DScaleFit, d_step, fit_dscale  # noqa: F401 (old dk names)
from workbench.analysis.mu import MuResult, mu_bounds
from workbench.errors import (CONVERGED, FAILED, MAX_ITER, SYNTHESIS_FAILED, SYNTHESIS_FAILED_LATER,
                              SystemShapeError)
from workbench.lti.freq import default_grid
from workbench.lti.norms import hinf_norm, is_stable, lft_lower
from workbench.synthesis import hinfsyn_lmi, hinfsyn_riccati
from workbench.synthesis.central import AGREEMENT_RTOL, evaluation_agreement, loop_balanced_controller

__all__ = ["DKIteration", "DKOptions", "DKResult", "dk_iteration", "k_step", "k_step_options", "scale_plant",
           "riccati_fallback", "warm_k_options", "analysed_controller"]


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
        ``F_l(P, K)`` internally stable (eigenvalues, :func:`workbench.lti.norms.is_stable`).
    verified : bool
        Stable unscaled loop whose μ bounds were recomputed (upper ≥ lower is
        asserted by :func:`workbench.analysis.mu.mu_bounds`).
    time_s : float
        Wall time of the step (K step and verification; the D fit before it
        is in the previous step's ``dstep_time_s``).
    dstep_time_s : float
        Wall time of the D step that followed this K step (the fits, the scaled
        plant and its γ bound; 0 if none).
    cpu_s, dstep_cpu_s : float
        The same two as CPU time of this process (``time.process_time()``; the
        measure benchmarks compare on a shared machine).
    K : control.StateSpace or None
        This step's controller (not shown in the repr).
    fits : tuple of DScaleFit or None
        The D-scale fits of this step's scaled plant (``None`` for d = 1).
    mu_peak_cover : float
        Peak μ upper bound of the same loop over the complex cover of the structure (each
        real scalar taken as complex; equal to ``mu_peak`` without real blocks).
    evaluation_agreement : float
        :func:`workbench.synthesis.central.evaluation_agreement` of the unscaled loop in the
        controller's coordinates (:func:`analysed_controller`; ``nan`` if no stable K): how far
        the Hessenberg evaluation the μ bounds use is from the refined solve, relative.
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
    cpu_s: float = 0.0
    dstep_cpu_s: float = 0.0
    mu_peak_cover: float = np.nan
    evaluation_agreement: float = np.nan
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
        ``CONVERGED`` (μ stopped improving), ``MAX_ITER``,
        ``SYNTHESIS_FAILED`` (the first K step gave no stabilising
        controller: K is None), ``SYNTHESIS_FAILED_LATER`` (a later K step
        gave none; K is the best one so far); constants of :mod:`workbench.errors`.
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
        """A verified best controller exists (``CONVERGED``, ``MAX_ITER``, or
        ``SYNTHESIS_FAILED_LATER``: a later K step failed, the best earlier one stands)."""
        return self.K is not None and self.status in (CONVERGED, MAX_ITER, SYNTHESIS_FAILED_LATER)

    @property
    def controller_order(self) -> int:
        """States of the best controller (``-1`` if none)."""
        return int(self.K.nstates) if self.K is not None else -1


def scale_plant(P, fits, bs, nmeas, ncon):
    r"""``diag(D_L, I) P diag(D_R^{-1}, I)`` on the exogenous channels; fits[i] is None for d_i = 1.

    ``D_L = diag(d_i I_{c_i})`` scales the outputs ``z`` (M's rows),
    ``D_R = diag(d_i I_{r_i})`` the inputs ``w`` (M's columns).
    """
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


def riccati_fallback():
    """The SB10AD route when slycot is installed (it is an optional dependency), else None."""
    try:
        import slycot  # noqa: F401  (only probed: hinfsyn_riccati imports it itself)
    except ImportError:
        return None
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


def k_step(Ps, nmeas, ncon, synthesize, synth_options, fallback, gamma_bound, warm_options=None):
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


def analysed_controller(P, K, nmeas: int, ncon: int):
    """A K step's controller in coordinates in which its unscaled loop can be analysed.

    Parameters
    ----------
    P : control.StateSpace
        The unscaled generalized plant (the one μ is computed on).
    K : control.StateSpace
    nmeas, ncon : int

    Returns
    -------
    (control.StateSpace, control.StateSpace, float)
        The controller, ``F_l(P, K)`` and the loop's evaluation agreement
        (:func:`workbench.synthesis.central.evaluation_agreement`). ``K`` as given where the
        agreement is within :data:`workbench.synthesis.central.AGREEMENT_RTOL`, else its
        loop-balanced realization (:func:`workbench.synthesis.central.loop_balanced_controller`)
        where that agrees better.

    Notes
    -----
    The synthesis' own gate judges the loop with the plant it was given; a K step's plant is
    D-scaled and never evaluated again, so its gate is off (:func:`k_step_options`) and the
    loop the D step and the μ bounds do evaluate is judged here. The agreement is recorded
    (``DKIteration.evaluation_agreement``), not enforced: the iteration's μ are grid values,
    and the result's bound is certified by :func:`workbench.analysis.mu_interval.certify_intervals`.
    """
    N = lft_lower(P, K, nmeas, ncon)
    agree = evaluation_agreement(P, N, np.linalg.eigvals(N.A))[0]
    if agree <= AGREEMENT_RTOL:
        return K, N, float(agree)
    Kb = loop_balanced_controller(P, K, nmeas, ncon)
    Nb = lft_lower(P, Kb, nmeas, ncon)
    agree_b = evaluation_agreement(P, Nb, np.linalg.eigvals(Nb.A))[0]
    return (Kb, Nb, float(agree_b)) if agree_b < agree else (K, N, float(agree))


def k_step_options(synthesize, synth_options) -> dict:
    """The options of every K step: ``synth_options``, with ``loop_shift=False`` for the default
    :func:`workbench.synthesis.hinfsyn_lmi` unless given.

    A D-scaled plant has ``D11 != 0``, where ``hinfsyn_lmi``'s default is the loop-shifted
    central controller at 1.001 × the Riccati bisection's end (:mod:`workbench.synthesis.loop_shift`).
    Its K steps are ~10x cheaper, but the iteration progresses more slowly: on Skogestad &
    Postlethwaite's p. 325 eight such K steps end at μ 1.0236 (6.7 s CPU), where eight LMI K steps
    (stage 2 minimizing γ below its level) reach 1.0096 (56 s CPU; the book: 1.02). The K steps keep the LMIs;
    ``synth_options={"loop_shift": True}`` asks for the central ones. ``evaluation_gate=False``
    unless given: the central route's evaluation gate judges the D-scaled plant's loop, which
    no later step evaluates (Barros et al.'s spring-mass example: central controllers whose
    scaled loop disagreed by 6e-3 were refused, the LMIs then failed, and D-K spent 4 CPU
    minutes in the fallback to stop at 1.1123 instead of 1.102); :func:`analysed_controller`
    judges the unscaled loop instead.
    """
    out = dict(synth_options or {})
    if synthesize is hinfsyn_lmi:
        out.setdefault("loop_shift", False)
        # the scaled plant's loop is not the one analysed: analysed_controller judges that one
        out.setdefault("evaluation_gate", False)
    return out


def warm_k_options(syn, synthesize, synth_options):
    """``{omega0, realizations}`` of a verified ``hinfsyn_lmi`` result, for the next K step."""
    prec = getattr(syn, "preconditioning", None) or {}
    # A Riccati-started result (stage 2 alone at the bisection's level) is not warm-started:
    # the default realization order then costs one solve per realization that fails, while
    # the previous realization's omega0 can be one in which the fixed-level LMI of the
    # scaled plant fails and the warm call drops into the stage-1 pass and its escalations
    # (S&P p325, K step 1: 193 s CPU for gamma 1.148 instead of 3.2 s for 1.042).
    if getattr(getattr(syn, "solver_stats", None), "stage1_status", None) == "riccati":
        return None
    if (synthesize is not hinfsyn_lmi or not getattr(syn, "ok", False) or "omega0" in synth_options
            or "realizations" in synth_options or "realization" not in prec or "omega0" not in prec):
        return None
    return {"omega0": float(prec["omega0"]), "realizations": [(prec["realization"], 1.0)]}


# ---------------------------------------------------------------------------
# The iteration
# ---------------------------------------------------------------------------
@dataclass(frozen=True)
class DKOptions:
    """The knobs of :func:`dk_iteration` (each also a keyword of it).

    Attributes
    ----------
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
        :func:`workbench.synthesis.hinfsyn_lmi`.
    fallback : "auto", None or callable
        K step tried when the primary one returns no verified controller, or a
        γ above ``1.02 ×`` the bound the previous controller attains on the
        scaled plant.  ``"auto"``: :func:`workbench.synthesis.hinfsyn_riccati` when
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
        With the default :func:`workbench.synthesis.hinfsyn_lmi`: start each K step
        from the realization and frequency scale ``omega0`` of the previous
        verified one (the D-scales barely move the plant's bandwidth), and
        repeat the full realization search only when that result is weak
        (no verified K, or γ above ``1.02 × γ_bound``).  Saves the LMI
        solves of the realizations tried in vain.
    callback : callable, optional
        ``callback(iteration)`` with each :class:`DKIteration` as it is
        recorded (progress reporting; its return value is ignored).

    """

    max_iter: int = 6
    fit_order: int | None = None
    omega: Any = None
    fit_tol: float = 0.01
    max_fit_order: int = 4
    improve_rtol: float = 1e-3
    synthesize: Callable | None = None
    synth_options: dict | None = None
    fallback: Any = "auto"
    final_adaptive: bool = True
    accept_unverified: bool = True
    root_range: float = ROOT_RANGE
    callback: Callable | None = None
    warm_k_step: bool = True

    @classmethod
    def from_kwargs(cls, options: "DKOptions | None" = None, **kw) -> "DKOptions":
        """``options`` (or the defaults) updated by keywords; a keyword that is not a field is a
        :class:`TypeError` naming it."""
        names = {f.name for f in dataclasses.fields(cls)}
        bad = sorted(set(kw) - names)
        if bad:
            raise TypeError(f"dk_iteration: unknown option(s) {bad}; expected some of {sorted(names)}")
        return dataclasses.replace(options if options is not None else cls(), **kw)


def dk_iteration(P, nmeas: int, ncon: int, blocks, options: DKOptions | None = None, **kw) -> DKResult:
    r"""μ-synthesis by D-K iteration.

    Parameters
    ----------
    P : control.StateSpace
        Generalized plant; inputs ``[w; u]``, outputs ``[z; y]`` with the last
        ``ncon`` inputs controls and the last ``nmeas`` outputs measurements;
        the exogenous part is ``Σc × Σr`` for ``blocks``.
    nmeas, ncon : int
    blocks : BlockStructure or mussv list
        Uncertainty + performance structure of the exogenous channels (complex full blocks
        and real 1×1 scalars; the last block's scale is fixed to 1). Real scalars: the K and
        D steps run on the complex cover (each real scalar taken as complex, the D-only
        scalings of complex μ), while every K is judged, and the best one chosen, by the
        mixed μ of the real structure (``mu_peak``; the cover's in ``mu_peak_cover``). This
        is not a D,G-K iteration: no G scaling enters the K step, so the returned controller
        is the best of the complex-cover iterates by mixed μ.
    options : DKOptions, optional
        The knobs (maximum iterations, D-scale fit order and tolerance, the K step and its
        fallback, the final adaptive analysis, ...: see :class:`DKOptions`); keywords
        (``max_iter=4``, ``fit_order=2``, ...) override its fields.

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
    t0, c0 = time.perf_counter(), time.process_time()
    o = DKOptions.from_kwargs(options, **kw)
    max_iter, fit_order, omega, fit_tol, max_fit_order = o.max_iter, o.fit_order, o.omega, o.fit_tol, o.max_fit_order
    improve_rtol, synthesize, synth_options, fallback = o.improve_rtol, o.synthesize, o.synth_options, o.fallback
    final_adaptive, accept_unverified, root_range = o.final_adaptive, o.accept_unverified, o.root_range
    callback, warm_k_step = o.callback, o.warm_k_step
    bs = as_block_structure(blocks)
    bs_judge = bs
    if bs.has_real:
        if any(b.kind == "real" and b.rows > 1 for b in bs.blocks):
            raise SystemShapeError("dk_iteration takes real scalar blocks of size 1 only (a repeated real "
                                   f"block needs a matrix D-scale fit), got {bs.mussv()}")
        # K and D steps on the complex cover (each real scalar taken as a complex one);
        # every K judged, and the best chosen, by the mixed μ of the real structure
        bs = BlockStructure(tuple(Block("complex", 1, 1) if b.kind == "real" else b for b in bs.blocks))
    if not bs.all_full:
        raise SystemShapeError("dk_iteration supports complex full (and 1x1 scalar) blocks and real "
                               f"1x1 scalars only, got {bs.mussv()}")
    P = control.ss(P)
    nz, nw = bs.m_shape
    if P.noutputs != nz + nmeas or P.ninputs != nw + ncon:
        raise SystemShapeError(f"P is {P.noutputs}x{P.ninputs} but blocks {bs.mussv()} with nmeas={nmeas}, "
                               f"ncon={ncon} need {nz + nmeas}x{nw + ncon}")
    if int(max_iter) < 1:
        raise SystemShapeError(f"max_iter must be >= 1, got {max_iter!r}")
    if synthesize is None:
        synthesize = hinfsyn_lmi
    if fallback == "auto":
        fallback = riccati_fallback()
    elif fallback is not None and not callable(fallback):
        raise SystemShapeError(f"fallback must be 'auto', None or a callable, got {fallback!r}")
    synth_options = k_step_options(synthesize, synth_options)
    # the D fits work in log ω over the dynamics: no DC point, no tail (the reported μ of the
    # result is re-analysed on it too; report.analyze gives the H∞ loop its own DC-up grid)
    omega = default_grid(P, 80, dc=False, tail_decades=0) if omega is None else np.asarray(omega, float)
    m = len(bs.blocks)
    Ps, fits = P, [None] * m
    gamma_bound, fit_peak, fit_err = np.nan, np.nan, np.nan
    warm_k = None
    iters = []
    best = None            # (mu, K, index, MuResult, N, fits)
    status, reason = MAX_ITER, f"max_iter={max_iter} K steps done"
    for k in range(int(max_iter)):
        ts, cs = time.perf_counter(), time.process_time()
        syn, label = k_step(Ps, nmeas, ncon, synthesize, synth_options, fallback, gamma_bound,
                             warm_options=warm_k)
        K = getattr(syn, "K", None)
        orders = tuple(f.order if f is not None else 0 for f in fits)
        common = dict(fit_orders=orders, gamma_bound=float(gamma_bound), fit_peak=float(fit_peak),
                      fit_error=float(fit_err),
                      scaled_plant_order=int(Ps.nstates), k_step=label, K=K, fits=tuple(fits),
                      synthesis_status=str(getattr(syn, "status", FAILED)))
        usable = K is not None and (getattr(syn, "ok", False) or accept_unverified)
        N, agree = None, np.nan
        if usable:
            K, N, agree = analysed_controller(P, K, nmeas, ncon)
            common["K"] = K
        stable = bool(N is not None and is_stable(N))
        if not stable:
            iters.append(DKIteration(k, float(getattr(syn, "gamma", np.nan)), np.inf if usable else np.nan,
                                     np.nan, int(control.ss(K).nstates) if K is not None else -1,
                                     closed_loop_stable=False, verified=False,
                                     time_s=time.perf_counter() - ts, cpu_s=time.process_time() - cs,
                                     **common))
            if callback is not None:
                callback(iters[-1])
            status = SYNTHESIS_FAILED if best is None else SYNTHESIS_FAILED_LATER
            reason = (f"K step {k} ({label}) gave no stabilising controller: status "
                      f"{common['synthesis_status']}" + (f" ({getattr(syn, 'reason', '')})"
                                                         if getattr(syn, "reason", "") else ""))
            break
        res = mu_bounds(N, bs, omega, adaptive=False)
        judged = res if bs_judge is bs else mu_bounds(N, bs_judge, omega, adaptive=False)
        mu_pk, mu_lo = float(judged.peak_upper), float(judged.peak_lower)
        iters.append(DKIteration(k, float(syn.gamma), mu_pk, mu_lo, int(control.ss(K).nstates),
                                 closed_loop_stable=True, verified=True, time_s=time.perf_counter() - ts,
                                 cpu_s=time.process_time() - cs, mu_peak_cover=float(res.peak_upper),
                                 evaluation_agreement=agree, **common))
        if callback is not None:
            callback(iters[-1])
        warm_k = warm_k_options(syn, synthesize, synth_options) if warm_k_step else None
        improved = best is None or mu_pk < best[0] * (1 - improve_rtol)
        prev_best = best
        if best is None or mu_pk < best[0]:
            best = (mu_pk, K, k, judged, N, fits)
        if not improved:
            status = CONVERGED
            reason = (f"mu peak {mu_pk:.6g} of K step {k} is not below the previous best {prev_best[0]:.6g} "
                      f"(iteration {prev_best[2]}) by more than improve_rtol={improve_rtol:g}; best: iteration "
                      f"{best[2]}, {best[0]:.6g}")
            break
        if k == int(max_iter) - 1:
            break
        # D step from the best loop so far (it is the current one: it improved)
        td, cd = time.perf_counter(), time.process_time()
        fits, fit_peak, fit_err = d_step(N, res, bs, fit_order=fit_order, fit_tol=fit_tol,
                                          max_fit_order=max_fit_order, warm=best[5] if k > 0 else None,
                                          root_range=root_range)
        Ps = scale_plant(P, fits, bs, nmeas, ncon)
        gamma_bound = float(hinf_norm(lft_lower(Ps, K, nmeas, ncon)))
        iters[-1] = replace(iters[-1], dstep_time_s=time.perf_counter() - td, dstep_cpu_s=time.process_time() - cd)
    if best is None:
        return DKResult(K=None, mu_peak=np.nan, mu=None, iterations=tuple(iters), best_iteration=-1,
                        status=status, reason=reason, wall_time_s=time.perf_counter() - t0,
                        cpu_time_s=time.process_time() - c0)
    mu_final, Kb, kb, res_final, Nb, _ = best
    if final_adaptive:
        res_final = mu_bounds(Nb, bs_judge, omega, adaptive=True)
    return DKResult(K=Kb, mu_peak=float(res_final.peak_upper), mu_peak_lower=float(res_final.peak_lower),
                    mu=res_final, iterations=tuple(iters), best_iteration=int(kb), status=status, reason=reason,
                    wall_time_s=time.perf_counter() - t0, cpu_time_s=time.process_time() - c0)
