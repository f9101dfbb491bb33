r"""H-infinity synthesis: the strategy of the LMI route, and the dispatch between the routes.

:func:`hinfsyn_lmi` first tries the verified DGKF central controller (of the plant, or of its
ε-regularized plant if singular: :mod:`~workbench.synthesis.central`,
:mod:`~workbench.synthesis.central_regularized`); where none is accepted, realizations of the
preconditioned plant (:mod:`~workbench.synthesis.precondition`) and, on each, the LMI formulations in turn - the
reduced LMIs of singular problems (:mod:`~workbench.synthesis.lmi_reduced`), the projected LMIs
(:mod:`~workbench.synthesis.lmi_projected`), the SGC LMIs (:mod:`~workbench.synthesis.lmi_sgc`)
- until a controller verifies (:mod:`~workbench.synthesis.result`); it then loosens the
compactness bound while that bound limits the result, and tries the eps-regularized Riccati
route (:mod:`~workbench.synthesis.regularized`) on singular plants whose LMI result stays above
the back-off of the lowest gamma_opt found. :func:`hinfsyn` dispatches to it or to the SB10AD
route (:mod:`~workbench.synthesis.riccati`). Bad *input* raises
:class:`~workbench.errors.SystemShapeError`, solver trouble is a status.

For the paper's design (Zhang, Alleyne & Zheng 2005, Section 5, Fig. 7(b),
weights Eqs. 10-16, plant Eq. 17, reference Eq. 18) the generalized plant has
16 states, 5 disturbance inputs [w, d1..d4], 1 control, 3 performance
outputs [z, e1, e2] and 2 measurements [y1, y2].
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from workbench.errors import (INFEASIBLE, OPTIMAL, OPTIMAL_INACCURATE, SOLUTION_PRESENT, SOLVER_ERROR, UNAVAILABLE,
                              VERIFICATION_FAILED, SystemShapeError)
from workbench.synthesis import lmi_projected, lmi_reduced, lmi_sgc
from workbench.synthesis.bracket import certified_lower_bound, riccati_start_level, with_certified_bracket
from workbench.synthesis.central import central_attempt, trusted_pole_bound
from workbench.synthesis.central_regularized import regularized_central_attempt, singular
from workbench.synthesis.chain import Attempt, D22Shift, Preconditioning, SynthesisChain
from workbench.synthesis.partition import PartitionedPlant, partition_plant
from workbench.synthesis.precondition import auto_omega0
from workbench.synthesis.regularized import regularized_result
from workbench.synthesis.result import (VERIFY_NORM_RTOL, VERIFY_RESPONSE_RTOL, VERIFY_STABILITY_RTOL, HinfResult,
                                        build_result)
from workbench.synthesis.riccati import hinfsyn_riccati, riccati_regularity
from workbench.threads import single_blas_thread

__all__ = ["HinfOptions", "HinfResult", "hinfsyn", "hinfsyn_lmi", "hinfsyn_riccati", "partition_plant",
           "controller_result", "select_verified", "with_certified_bracket", "certified_lower_bound",
           "riccati_start_level", "ESCALATED_BOUNDS", "VERIFY_NORM_RTOL", "VERIFY_RESPONSE_RTOL",
           "VERIFY_STABILITY_RTOL"]

#: Looser stage-1 bounds tried in turn while the best verified controller's
#: stage 1 was limited by the bound (see :attr:`HinfOptions.escalate`).
ESCALATED_BOUNDS = (1e5, 1e6, 1e7)

FORMULATIONS = {"auto": ("reduced", "projected", "sgc"), "reduced": ("reduced",), "projected": ("projected",),
                "sgc": ("sgc",), "regularized": ()}
REALIZATIONS = ("balanced", "sectioned", "scaled", "original")
# the stage 1 + stage 2 of each formulation, all with the same signature and return convention
ATTEMPTS = {"reduced": lmi_reduced.attempt, "projected": lmi_projected.attempt, "sgc": lmi_sgc.attempt}


@dataclass(frozen=True)
class HinfOptions:
    """The knobs of :func:`hinfsyn_lmi`: the algorithm's, and the solver's in ``solver_options``.

    Attributes
    ----------
    backoff : float
        After minimizing gamma (``gamma_opt``), the LMI is re-solved at the
        fixed level ``gamma_lmi = backoff * gamma_opt`` (default 1.01, i.e.
        1 % above the optimum) with an objective that makes the controller
        reconstruction well conditioned.  Controllers at the optimum itself
        have near-singular ``I - XY`` and hence very fast poles.
    precondition : bool
        Frequency scaling ``s -> w0 s`` (w0 = geometric mean of the plant
        pole magnitudes, those below 1e-3 of the largest excluded), a
        balanced realization of the shifted plant, and unit-norm scaling of
        the u and y channels.  All undone in the returned K.  If no verified
        controller results, the balanced realization at w0/100, a
        diagonally scaled realization, the balanced one at 100 w0 and the
        original realization are tried in turn.
    solver : str
        cvxpy solver name (default "CLARABEL").
    verbose : bool
    omega0 : float, optional
        Overrides the automatic w0 (and is then not varied).
    bound : float, optional
        Compactness bound on X, Y in the scaled problem; default: 1e4, then
        1e3, 1e2 if the solver fails.
    eps : float
        Strictness margin of the LMIs (default 1e-8).
    realizations : sequence, optional
        Realizations to try, each a name ("balanced", "scaled", "original")
        or a ``(name, factor on the automatic w0)`` pair.
    formulation : str
        "auto" (default): for plants whose projected LMIs leave blocks of X
        or Y free (singular D12/D21 structure) the reduced LMIs of
        :mod:`workbench.synthesis.lmi_reduced` first, kept if that controller
        is within half the back-off of their gamma_opt; then the projected
        LMIs, then the SGC LMIs if that controller does not verify or its
        stage 1 hit the compactness bound; "reduced"; "projected"; "sgc";
        "regularized": only the eps-regularized Riccati route, which needs D11 = 0.
    regularize : bool
        Default True: a singular plant (D12 / D21 rank deficient) first gets the central route on its
        ε-regularized plant (``central``); with D11 = 0 and its best verified LMI controller more than the
        back-off above the lowest gamma_opt (or none), the ε scan of :mod:`~workbench.synthesis.regularized` too.
    escalate : bool
        Default True: while the best verified controller's stage 1 was
        limited by the compactness bound, re-solve in its coordinates with the
        bound raised to 1e5, 1e6, 1e7 and keep the best verified.
    solver_options : dict
        Passed to ``cvxpy.Problem.solve`` (e.g. Clarabel's ``tol_gap_rel``, ``max_iter``).
    bracket : bool
        Default True: give the verified result a certified lower bound on the optimum
        (:func:`with_certified_bracket`: ``gamma_lower``, ``bounds_note``).
    riccati_start : bool
        Default True: where the preconditioned plant meets the Riccati assumptions
        (:func:`workbench.synthesis.dgkf.riccati_assumptions`), the LMI stage 1 (minimize γ) is
        replaced by a Riccati γ bisection (:func:`riccati_start_level`) and only stage 2 is
        solved, at ``backoff`` times its feasible end; stage 1 runs where the assumptions fail
        (singular plants) or that stage 2 yields no verified controller. ``gamma_solver_min``
        is then the bisection's feasible end. The controller is certified and verified as on
        the stage-1 path.
    central : bool
        Default True (with ``formulation="auto"``): where the preconditioned plant (first
        realization tried) meets the Riccati assumptions (with ``D11 != 0`` loop-shifted,
        ``loop_shift``), return the DGKF central controller at ``central_backoff`` times the
        Riccati bisection's feasible end (:mod:`workbench.synthesis.central`), raised to 1.003,
        1.01, 1.03 times it while that controller does not verify, its fastest closed-loop pole
        is above :func:`workbench.synthesis.central.trusted_pole_bound`, or its closed loop's
        Hessenberg evaluation (the one μ and the margins use) disagrees with the verification's
        refined solve (:func:`workbench.synthesis.central.evaluation_agreement`); no LMI is
        solved then (``result.method == "riccati_central"``). A singular plant (with
        ``regularize``) gets, on the first realization, the central controller of its
        ε-regularized plant once γ(ε) settles, under the same gates
        (:mod:`workbench.synthesis.central_regularized`, formulation ``"central_regularized"``;
        COMPleib AC11 in ~0.05 s CPU instead of the LMIs' ~0.2-0.3 s). The LMIs answer where neither applies
        or no level is accepted (the refused levels are in ``solver_stats.attempts``);
        ``central=False`` always solves them. Why the default: MATLAB ``hinfsyn``'s answer (its
        Riccati method) at the cost of two AREs instead of an interior-point solve (the paper's
        plant: ~0.05 s instead of ~0.7 s CPU), γ close to the level (paper: 0.98654 at 1.001 x
        the feasible end; the LMI stage 2: 0.98689), the same verification and pole bound.
    central_backoff : float
        The first level of the central route, relative to the bisection's feasible end
        (default 1.001; >= 1).
    loop_shift : bool
        Default True: the central route also on ``D11 != 0`` plants, as the central controller
        of the loop-shifted plant (:mod:`workbench.synthesis.loop_shift`; COMPleib's AC4 and
        NN13 in ~0.03 s at 1.0011 × the reference, against the LMIs' 0.15–0.9 s), its states
        scaled (:func:`workbench.synthesis.loop_shift.state_scaling`) and accepted only under
        the central route's gates. ``False``: such plants go to the LMIs. (Unscaled, the
        controller of Skogestad & Postlethwaite's p. 325 verified but its loop evaluated to
        14.2 at ω = 0 in the Hessenberg form against the true 1.18, and μ read 4.88 there.)
    evaluation_gate : bool
        Default True: a central controller is accepted only where its closed loop with the
        plant given evaluates in the Hessenberg form as the refined solve does
        (:func:`workbench.synthesis.central.evaluation_agreement`), tried in its own
        coordinates, then loop-balanced (:func:`workbench.synthesis.central.loop_balanced_controller`).
        ``False`` is for a caller that analyses the controller on another plant and judges that
        loop itself: the K steps of D-K iteration, whose D-scaled plant no later layer evaluates
        (:func:`workbench.analysis.dk.analysed_controller` judges the unscaled loop).

    Raises
    ------
    SystemShapeError
        (a ValueError) naming the field whose value is invalid.
    """

    backoff: float = 1.01
    precondition: bool = True
    solver: str = "CLARABEL"
    verbose: bool = False
    omega0: float | None = None
    bound: float | None = None
    eps: float = 1e-8
    realizations: tuple | None = None
    formulation: str = "auto"
    regularize: bool = True
    escalate: bool = True
    solver_options: dict = field(default_factory=dict)
    bracket: bool = True
    riccati_start: bool = True
    central: bool = True
    central_backoff: float = 1.001
    loop_shift: bool = True
    evaluation_gate: bool = True

    def __post_init__(self):
        def bad(name, want):
            raise SystemShapeError(f"{name} must be {want}, got {getattr(self, name)!r}")

        def number(x):
            return isinstance(x, (int, float, np.integer, np.floating)) and not isinstance(x, bool)

        if not (number(self.backoff) and np.isfinite(self.backoff) and self.backoff >= 1.0):
            bad("backoff", "a finite number >= 1")
        if not (number(self.central_backoff) and np.isfinite(self.central_backoff) and self.central_backoff >= 1.0):
            bad("central_backoff", "a finite number >= 1")
        if self.formulation not in FORMULATIONS:
            bad("formulation", "'auto', 'reduced', 'projected', 'sgc' or 'regularized'")
        if self.omega0 == "auto":
            object.__setattr__(self, "omega0", None)
        if self.omega0 is not None and not (number(self.omega0) and np.isfinite(self.omega0) and self.omega0 > 0):
            bad("omega0", "a positive finite number, 'auto' or None")
        if self.bound is not None:
            if not (number(self.bound) and self.bound > 0):
                bad("bound", "a positive number or None")
            object.__setattr__(self, "bound", float(self.bound))
        if not (number(self.eps) and np.isfinite(self.eps) and self.eps >= 0):
            bad("eps", "a finite number >= 0")
        object.__setattr__(self, "eps", float(self.eps))
        if not isinstance(self.solver, str):
            bad("solver", "a cvxpy solver name")
        if not isinstance(self.loop_shift, (bool, np.bool_)):
            bad("loop_shift", "True or False")
        if self.realizations is not None:
            reals = tuple(r if isinstance(r, tuple) else (r, 1.0) for r in self.realizations)
            if not reals or not all(len(r) == 2 and r[0] in REALIZATIONS and (r[1] is None or number(r[1]))
                                    for r in reals):
                bad("realizations", f"a non-empty sequence of names in {REALIZATIONS} or (name, factor) pairs")
            object.__setattr__(self, "realizations", reals)
        if not isinstance(self.solver_options, dict):
            bad("solver_options", "a dict")
        for name in ("precondition", "verbose", "regularize", "escalate", "bracket", "riccati_start", "central",
                     "evaluation_gate"):
            object.__setattr__(self, name, bool(getattr(self, name)))
        object.__setattr__(self, "solver_options", dict(self.solver_options))

    @classmethod
    def from_kwargs(cls, options: "HinfOptions | None" = None, **kw) -> "HinfOptions":
        """``options`` (or the defaults) updated by keywords; a keyword that is not a field
        is a solver option (the ``**options`` of :func:`hinfsyn_lmi`)."""
        names = {f.name for f in dataclasses.fields(cls)}
        known = {k: v for k, v in kw.items() if k in names}
        extra = {k: v for k, v in kw.items() if k not in names}
        base = options if options is not None else cls()
        solver_options = {**base.solver_options, **known.pop("solver_options", {}), **extra}
        return dataclasses.replace(base, **known, solver_options=solver_options)


@single_blas_thread
def hinfsyn_lmi(P, nmeas, ncon, options: HinfOptions | None = None, **kw) -> HinfResult:
    r"""Full-order H-infinity synthesis by LMI, preconditioned and verified.

    Parameters
    ----------
    P : control.StateSpace
        Continuous generalized plant; the last ``nmeas`` outputs are
        measurements, the last ``ncon`` inputs are controls.
    nmeas, ncon : int
    options : HinfOptions, optional
        The knobs (see :class:`HinfOptions`).
    **kw
        Fields of :class:`HinfOptions` (``backoff=1.02``, ``formulation="sgc"``, ...) that
        override ``options``; any other keyword is a solver option passed to
        ``cvxpy.Problem.solve``.

    Returns
    -------
    HinfResult
        ``method="lmi"``, or ``"riccati_regularized"`` when the regularized
        route gave the best verified controller (then ``gamma_lmi`` is the
        Riccati level of the regularized plant and ``gamma_opt`` its minimum
        at the chosen eps; the LMI attempts remain in
        ``solver_stats["attempts"]``).

    Notes
    -----
    With ``D22 = 0`` (a nonzero D22 is removed first and K is transformed
    back, ``K = K0 (I + D22 K0)^{-1}``), the closed loop satisfies
    ``||T_zw||_inf < gamma`` for some controller of order n iff there are
    symmetric X, Y and matrices Ah, Bh, Ch, Dh with

    .. math::

        \begin{bmatrix}
        AY + YA^T + B_2\hat C + (\cdot)^T & * & * & * \\
        \hat A + (A + B_2 \hat D C_2)^T & XA + A^TX + \hat B C_2 + (\cdot)^T & * & * \\
        (B_1 + B_2 \hat D D_{21})^T & (XB_1 + \hat B D_{21})^T & -\gamma I & * \\
        C_1 Y + D_{12}\hat C & C_1 + D_{12}\hat D C_2 & D_{11} + D_{12}\hat D D_{21} & -\gamma I
        \end{bmatrix} \prec 0, \qquad
        \begin{bmatrix} Y & I \\ I & X \end{bmatrix} \succ 0 .

    Eliminating Ah..Dh (projection lemma) leaves the projected LMIs of
    Gahinet & Apkarian (1994) in X, Y alone
    (:func:`workbench.synthesis.lmi_projected.projected_lmis`), about a quarter of the
    interior-point work per iteration; the default ``formulation="auto"`` solves both stages
    on them and then computes Ah..Dh at the stage-2 X, Y and ``gamma = backoff * gamma_opt``
    from the SGC LMI in closed form
    (:func:`workbench.synthesis.lmi_sgc.explicit_controller_variables`, the LMI's
    maximum eigenvalue is checked < 0), falling back to the SGC stages
    below when that controller does not verify.  If the projected stage 1
    is limited by its compactness bound, the state is re-balanced with its
    X, Y (``T^T X T = T^{-1} Y T^{-T}`` diagonal) and stage 1 solved again
    while gamma_opt drops (up to 3 rounds).

    Strict inequalities are imposed with margin ``eps``; ``tr X, tr Y <= n bound``
    and ``||[Ah Bh; Ch Dh]||_F <= bound^2`` make the feasible set compact (singular
    problems have an unattained infimum; the bound is tried at 1e4, then
    1e3 and 1e2 if the solver fails).  Stage 2 (the back-off) solves

    .. math::

        \min\; \gamma_2/\gamma_{opt} + 10^{-3}\Big(\frac{tr X + tr Y}{n\,s_{XY}}
              + \frac{\|[\hat A\ \hat B; \hat C\ \hat D]\|_F}{s_H}\Big)
        \quad \text{s.t.}\quad LMI(\gamma_2),\ \gamma_2 \le backoff\cdot\gamma_{opt},\
        \begin{bmatrix} Y & \beta I \\ \beta I & X \end{bmatrix} \succeq 0,

    (s_XY, s_H: the stage-1 sizes) for beta = 1.02, then 1.005, 1.001 until
    feasible.  The coupling constraint gives ``eig(XY) >= beta^2``, keeping
    ``I - XY`` (hence M, N) away from singular - the cause of the
    near -1e8 rad/s pole of near-optimal Riccati controllers; at
    gamma_opt itself it is infeasible, hence the back-off.
    ``gamma_lmi`` is the certified gamma_2 (<= backoff * gamma_opt).  The
    controller follows from ``N M^T = I - XY``
    (:func:`workbench.synthesis.lmi_sgc.reconstruct`).

    If gamma_opt is far from 1 (outside [0.2, 5]) the problem is re-solved
    with z and w scaled by ``1/sqrt(gamma_opt)`` (the norm scales by
    ``1/gamma_opt`` exactly) and the better verified controller is kept.

    The returned ``gamma`` is recomputed from ``lft_lower(P, K)`` and the
    result is verified (stable closed loop, gamma <= gamma_lmi (1 + 1e-3)).
    """
    t0 = time.perf_counter()
    pl = partition_plant(P, nmeas, ncon)
    opts = HinfOptions.from_kwargs(options, **kw)
    if opts.formulation == "regularized" and np.any(pl.D11 != 0):
        raise SystemShapeError("formulation='regularized' needs D11 = 0 (the DGKF formulas of "
                               "workbench.synthesis.dgkf); this plant has a nonzero D11: use 'auto'")
    pl0, d22 = D22Shift.apply(pl)
    setup = _Setup(P, nmeas, ncon, pl, pl0, d22, t0)
    attempts, brackets = (), {}
    # The central route needs no SDP, so it runs before cvxpy is asked for.
    # (D11 != 0 with loop_shift, the default: loop-shifted away at each level, workbench.synthesis.loop_shift)
    if opts.central and opts.formulation == "auto" and (opts.loop_shift or np.all(pl0.D11 == 0)):
        res, attempts, brackets = _central(setup, opts)
        if res is not None:
            return res
    # cvxpy is imported lazily by the LMI modules (it is slow to import); its absence is a status
    try:
        import cvxpy as cp  # noqa: F401
    except ImportError as exc:  # pragma: no cover
        return build_result(P, None, nmeas, ncon, gamma_lmi=np.nan, gamma_solver_min=np.nan, backoff=opts.backoff,
                            status=UNAVAILABLE, reason=f"cvxpy is not installed ({exc})", method="lmi",
                            t0=t0, solver_stats={}, preconditioning={})
    forms = _formulations(pl0, opts)

    # 1. Realizations in turn, each with the formulations in turn, until one verifies.
    search = _search(setup, opts, forms, attempts, brackets)
    verified, attempts = list(search.verified), search.attempts

    # 2. A looser compactness bound while the bound limits the best verified result.
    if verified and opts.escalate and opts.bound is None:
        found, tried = _escalated(setup, opts, forms, verified, search.brackets)
        verified, attempts = verified + found, attempts + tried

    # 3. The eps-regularized Riccati route for singular plants.
    reg, tried = _regularized(setup, opts, verified, attempts)
    attempts += tried
    if reg is not None:
        verified.append(reg)

    # 4. A verified projected/reduced-LMI controller stiffer than the trusted bound: the SGC LMIs on its
    #    realization as well (their controller variables come from the solver, not from the
    #    explicit formula at a large X, Y).
    if verified:
        found, tried = _conditioned(setup, opts, verified)
        verified, attempts = verified + found, attempts + tried

    if verified:
        res = _with_attempts(select_verified(verified, trusted_pole_bound(pl.A)), attempts)
        if opts.bracket:
            res = with_certified_bracket(P, pl0, nmeas, ncon, res, brackets=list(search.brackets.values()))
        return dataclasses.replace(res, solve_time_s=time.perf_counter() - t0)
    if search.best is not None:
        return search.best
    return _failure(setup, opts, attempts)


@dataclass(frozen=True)
class _Setup:
    """The problem every step of one :func:`hinfsyn_lmi` call works on (read only)."""

    P: Any
    nmeas: int
    ncon: int
    pl: PartitionedPlant      # the partitioned P
    pl0: PartitionedPlant     # with D22 = 0 (step 1 of the chain)
    d22: D22Shift
    t0: float                 # time.perf_counter() at the start of the call


@dataclass(frozen=True)
class _Search:
    """The outcome of the realization search (step 1) or of a narrowed re-solve.

    ``attempts``: every attempt so far, those it started with included; ``brackets``: the
    Riccati bisection of each ``(realization, omega0)`` it looked at (None: none).
    """

    verified: tuple
    best: Any
    attempts: tuple
    brackets: dict


def _with_attempts(res: HinfResult, attempts) -> HinfResult:
    return dataclasses.replace(res, solver_stats=dataclasses.replace(res.solver_stats, attempts=tuple(attempts)))


def _formulations(pl0, opts) -> tuple:
    """The formulations to try: the reduced LMIs exist only when the projected ones leave part
    of X or Y out (a structural property: invariant under the preconditioning)."""
    forms = FORMULATIONS[opts.formulation]
    if not lmi_reduced.reducible((lmi_reduced.chain(pl0, "X"), lmi_reduced.chain(pl0, "Y"))):
        if forms == ("reduced",):
            raise SystemShapeError("formulation='reduced' needs a plant whose projected LMIs leave a "
                                   "block of X or Y free (singular D12/D21 structure); this one has none")
        forms = tuple(f for f in forms if f != "reduced")
    return forms


def _search(setup: _Setup, opts: HinfOptions, forms, attempts=(), brackets=None) -> _Search:
    """Step 1: the realizations in turn, each with the formulations in turn, until one verifies.

    First pass (plants that meet the Riccati assumptions): stage 2 alone at the Riccati level,
    realization after realization; the second pass, with stage 1, only if that verified
    nothing, so that a realization in which the fixed-level LMI fails costs one solve, not the
    ladder of stage-1 bounds.
    """
    brackets = dict(brackets or {})
    verified, best = [], None
    w_auto = auto_omega0(setup.pl.A)
    for mode in (("riccati", "full") if opts.riccati_start else ("full",)):
        for real, wfac in _realizations(opts):
            if opts.omega0 is not None and wfac not in (1.0, None):
                continue            # a user-given omega0 is not varied
            tp = time.perf_counter()
            pl_s, pre = Preconditioning.apply(setup.pl0, real, _omega_use(opts, w_auto, wfac))
            times = {"precondition": time.perf_counter() - tp}
            br = None
            if mode == "riccati":
                if pre.key not in brackets:
                    tb = time.perf_counter()
                    brackets[pre.key] = riccati_start_level(pl_s)
                    times["riccati_bracket"] = time.perf_counter() - tb
                br = brackets[pre.key]
                if br is None or "projected" not in forms:
                    continue
            found, failed, attempts = _try_realization(setup, opts, _Link(pl_s, SynthesisChain(setup.d22, pre), times),
                                                       ("projected",) if br is not None else forms, br, attempts)
            verified += found
            best = failed if best is None else best
            # Stop at the first realization that verifies, unless its stage 1 was
            # limited by the compactness bound: then gamma_opt depends on the
            # coordinates (frequency scale) and the remaining realizations may
            # reach a lower gamma (Skogestad's p325 plant: 1.466 at the automatic
            # omega0, 1.189 at 100 omega0, Riccati 1.180); the best verified wins.
            if verified and not _limited(min(verified, key=lambda r: r.gamma), brackets, opts):
                break
        if verified:
            break
    return _Search(tuple(verified), best, attempts, brackets)


def _narrowed(setup: _Setup, opts: HinfOptions, forms) -> _Search:
    """A re-solve in given coordinates (``opts`` narrowed to one realization and omega0): the
    search of step 1 and the conditioning of step 4, no escalation, no regularized route, no
    bracket; its ``best`` is the result it would return (the lowest-γ verified controller,
    else the first unverified one), with the attempts that result records."""
    search = _search(setup, opts, forms)
    verified, attempts = list(search.verified), search.attempts
    if verified:
        found, tried = _conditioned(setup, opts, verified)
        verified, attempts = verified + found, attempts + tried
        best = _with_attempts(select_verified(verified, trusted_pole_bound(setup.pl.A)), attempts)
        return _Search(tuple(verified), best, attempts, search.brackets)
    if search.best is not None:
        recorded = search.best.solver_stats.attempts or ()
        return _Search((), search.best, recorded, search.brackets)
    return _Search((), _failure(setup, opts, attempts), attempts, search.brackets)


#: A verified controller within the trusted pole bound is preferred to a lower-γ one beyond it
#: when its γ is within this relative margin (the verification's own tolerance).
CONDITIONING_GAMMA_RTOL = VERIFY_NORM_RTOL


def select_verified(verified, bound):
    """The controller returned among the verified ones: the lowest γ, unless it puts a
    closed-loop pole beyond ``bound`` (:func:`workbench.synthesis.central.trusted_pole_bound`)
    and another one within the bound is within :data:`CONDITIONING_GAMMA_RTOL` of that γ."""
    best = min(verified, key=lambda r: r.gamma)
    inside = [r for r in verified if r.closed_loop_fastest_pole <= bound
              and r.gamma <= best.gamma * (1.0 + CONDITIONING_GAMMA_RTOL)]
    return min(inside, key=lambda r: r.gamma) if inside else best


def _conditioned(setup: _Setup, opts: HinfOptions, verified) -> tuple:
    """Step 4: the SGC LMIs on the best verified controller's realization when that controller
    is a projected- or reduced-LMI one whose fastest closed-loop pole is beyond the trusted
    bound: ``(its verified result in a list or [], its attempts)``.

    The explicit controller variables of those routes are computed at the stage-2 (or lifted)
    X, Y; when X, Y are large (COMPleib AC11: cond(I - XY) = 1.3e10) that formula gives a
    controller with poles at -5.6e10 rad/s on a plant whose poles are below 20 rad/s, a loop
    whose H∞ norm even SLICOT evaluates 0.3 % off. The SGC LMIs solve for the controller
    variables themselves (AC11: γ 2.8089 instead of 2.8162, fastest pole 1.7e3 rad/s).
    """
    cur = min(verified, key=lambda r: r.gamma)
    if (opts.formulation != "auto" or cur.method != "lmi" or cur.solver_stats.formulation not in ("projected", "reduced")
            or not cur.closed_loop_fastest_pole > trusted_pole_bound(setup.pl.A)):
        return [], ()
    pc = cur.preconditioning
    sub_opts = dataclasses.replace(opts, omega0=pc["omega0"], realizations=((pc["realization"], 1.0),),
                                   formulation="sgc", escalate=False, regularize=False, bracket=False, central=False)
    sub = _narrowed(setup, sub_opts, _formulations(setup.pl0, sub_opts))
    return ([sub.best] if sub.best.ok else []), tuple(dataclasses.replace(a, conditioning=True) for a in sub.attempts)


def _omega_use(opts: HinfOptions, w_auto, wfac):
    """The frequency scale a realization is tried at (None: the automatic one)."""
    return (1.0 if not opts.precondition else float(opts.omega0) if opts.omega0 is not None
            else None if wfac is None else w_auto * wfac)


def _central(setup: _Setup, opts: HinfOptions) -> tuple:
    """The central route of :attr:`HinfOptions.central`: ``(result or None, its attempts, its brackets)``.

    On the first realization, then (unless the realizations were given) the diagonally scaled
    and the original one while none is accepted: two AREs each, where the LMI route after a
    refusal costs an interior-point solve (a D,G-scaled 34-state plant: the sectioned
    realization's controller recomputed 1.8 % above its level, the scaled one's verified).
    Its bisections are returned in ``brackets`` (the LMI route that follows a refusal reuses
    them); an accepted result gets the certified bracket. A singular first realization gets the
    regularized plant's central controller (its bisections, no certificate for P, kept out).
    """
    first = _realizations(opts)[0]
    order = [first] + ([] if opts.realizations is not None else
                       [r for r in (("scaled", 1.0), ("original", None)) if r[0] != first[0]])
    attempts, brackets = (), {}
    for real, wfac in order:
        tp = time.perf_counter()
        pl_s, pre = Preconditioning.apply(setup.pl0, real, _omega_use(opts, auto_omega0(setup.pl.A), wfac))
        times = {"precondition": time.perf_counter() - tp}
        tb = time.perf_counter()
        br = riccati_start_level(pl_s)
        brackets[pre.key] = br
        times["riccati_bracket"] = time.perf_counter() - tb
        chain, where = SynthesisChain(setup.d22, pre), pre.info["realization"]
        kw = dict(pole_bound=trusted_pole_bound(setup.pl.A), first_backoff=opts.central_backoff, t0=setup.t0,
                  times=times, gate=opts.evaluation_gate)
        if br is not None:
            res, rec = central_attempt(setup.P, setup.nmeas, setup.ncon, pl_s, chain, br, where, **kw)
        elif real == first[0] and opts.regularize and singular(pl_s):
            # a singular plant: the central controller of its eps-regularized plant
            res, rec = regularized_central_attempt(setup.P, setup.nmeas, setup.ncon, pl_s, chain, where, **kw)
        else:
            res, rec = None, Attempt(realization=where, formulation="central", status=SOLVER_ERROR, verified=False,
                                     gamma_normalization=1.0, error="the Riccati assumptions fail in this "
                                     "realization, or the bisection gave no bracket")
        attempts += (rec,)
        if res is not None:
            res = _with_attempts(res, attempts)
            if opts.bracket:        # from the unregularized bisections only
                res = with_certified_bracket(setup.P, setup.pl0, setup.nmeas, setup.ncon, res,
                                             brackets=list(brackets.values()))
            return dataclasses.replace(res, solve_time_s=time.perf_counter() - setup.t0), attempts, brackets
    return None, attempts, brackets


def _realizations(opts: HinfOptions):
    """(realization, factor on the automatic omega0) pairs, in the order they are tried."""
    if opts.realizations is not None:
        return list(opts.realizations)
    # A slower frequency scale rescues plants whose slow (integrating)
    # dynamics dominate, e.g. COMPleib FS.
    return ([("balanced", 1.0), ("balanced", 1e-2), ("scaled", 1.0), ("balanced", 1e2), ("original", None)]
            if opts.precondition else [("original", None)])


@dataclass(frozen=True)
class _Link:
    """One realization of the chain: the preconditioned plant, the steps that undo it, and the
    wall times of preconditioning (and of the Riccati bisection, when one ran for it)."""

    plant: PartitionedPlant
    chain: SynthesisChain
    times: dict


def _try_realization(setup: _Setup, opts: HinfOptions, link: _Link, forms, br, attempts) -> tuple:
    """Every formulation (and gamma normalization) on one realization.

    ``br``: the Riccati bisection of this realization when the formulations are solved at its
    level without stage 1 (:func:`riccati_start_level`), else None. ``attempts``: those before
    this realization (each result records them with its own).

    Returns ``(verified results, first unverified result or None, attempts)``.
    """
    verified, best = [], None
    pinfo = link.chain.preconditioning.info
    norms_to_try = [1.0]
    while norms_to_try:
        c = norms_to_try.pop(0)
        chain = link.chain.normalized(c)
        pl_c = chain.normalization.apply(link.plant)
        for form in forms:
            start = None if br is None else br.upper / c
            extra = {} if start is None else {"gamma_start": start}
            out, stats, status, err = ATTEMPTS[form](pl_c, backoff=opts.backoff, solver=opts.solver,
                                                     verbose=opts.verbose, options=dict(opts.solver_options),
                                                     bound=opts.bound, eps=opts.eps, **extra)
            stats["formulation"] = form
            stats["stage_times_s"]["precondition"] = link.times["precondition"]
            if start is not None:
                stats["stage_times_s"]["riccati_bracket"] = link.times.get("riccati_bracket", 0.0)
                stats["riccati_start"] = chain.normalization.invert_level(start)
            stats["solver"] = opts.solver
            rec = Attempt(realization=pinfo["realization"], formulation=form, gamma_normalization=c, status=status,
                          error=err, cvxpy_status=dict(stats["cvxpy_status"]),
                          riccati_start=None if start is None else chain.normalization.invert_level(start),
                          gamma_solver_min=(chain.normalization.invert_level(stats["gamma_opt"])
                                            if "gamma_opt" in stats else None))
            if out is None:
                attempts += (rec,)
                continue
            gopt = chain.normalization.invert_level(out.gamma_solver_min)
            glmi = chain.normalization.invert_level(out.gamma_lmi)
            rec = dataclasses.replace(rec, gamma_solver_min=gopt)
            if (c == 1.0 and opts.precondition and not (0.2 <= gopt <= 5.0) and gopt > 0
                    and not any(abs(x - gopt) <= 0.05 * gopt for x in norms_to_try)):
                norms_to_try.append(gopt)
            res = controller_result(setup, chain, out.plant if out.plant is not None else pl_c, out.variables,
                                    gamma_solver_min=gopt, gamma_lmi=glmi, stats=stats, status=status,
                                    backoff=opts.backoff)
            if res is None:
                attempts += (dataclasses.replace(rec, status=SOLVER_ERROR,
                                                 error="controller reconstruction produced non-finite entries"),)
                continue
            attempts += (dataclasses.replace(rec, verified=res.verified, gamma=res.gamma),)
            # the result records the attempts up to and including its own
            res = _with_attempts(res, attempts)
            if res.ok:
                verified.append(res)
                # The SGC form is the fallback; it is also tried when the
                # projected stage 1 was limited by its compactness bound
                # (its bound differs, so its gamma_opt may be lower).  A
                # reduced-LMI controller is kept as final only if it is
                # within half the back-off of the reduced gamma_opt (an
                # estimate of the infimum; the projected route may do
                # better otherwise, as on COMPleib HE1).
                near_inf = (form != "reduced"
                            or res.gamma <= res.gamma_solver_min * (1.0 + 0.5 * (opts.backoff - 1.0)))
                if near_inf and not res.solver_stats.stage1_bound_active:
                    break
            elif best is None:
                best = res
    return verified, best, attempts


def _limited(res, brackets, opts) -> bool:
    """The compactness bound may have kept ``res`` above the optimum: its stage 1 (or, when
    Riccati-started, its stage 2's X, Y) was at the bound - unless a Riccati bisection already
    certifies that ``res.gamma`` is within the back-off of the optimum, where a looser bound or
    another realization cannot gain more than the back-off gives away (S&P p325's D-scaled
    plant: the near-integrator of W_p keeps tr X at the bound, and the realizations and
    escalated bounds tried after the verified 1.0417, certified >= 1.0368, cost 188 s CPU and
    found nothing lower)."""
    if not res.solver_stats.stage1_bound_active:
        return False
    lows = [b.lower for b in (brackets or {}).values() if b is not None and b.lower <= res.gamma * (1 + 1e-6)]
    return not (lows and res.gamma <= opts.backoff * max(lows))


def _escalated(setup: _Setup, opts: HinfOptions, forms, verified, brackets) -> tuple:
    """Step 2: re-solves in the best verified coordinates at the looser bounds of ESCALATED_BOUNDS:
    ``(the new verified results, their attempts)``.

    Singular problems: the infimum is approached only as X, Y (and the
    controller gain) grow, so a stage 1 limited by the compactness bound
    leaves gamma on the table.  Re-solve in the best verified coordinates with
    a looser bound while the bound limits the result (COMPleib UWV and NN17
    get closer to their references this way); the best verified result wins.
    """
    found, attempts = [], ()
    for b in ESCALATED_BOUNDS:
        cur = min(verified + found, key=lambda r: r.gamma)
        # A verified gamma below gamma_opt shows the same thing: a better
        # controller exists outside the bounded feasible set of stage 1.
        limited = (_limited(cur, brackets, opts)
                   or cur.gamma < cur.gamma_solver_min * (1.0 - 1e-3))
        if not limited:
            break
        pc = cur.preconditioning
        sub = _narrowed(setup, dataclasses.replace(
            opts, omega0=pc["omega0"], bound=b, realizations=((pc["realization"], 1.0),), escalate=False,
            regularize=False, bracket=False), forms)
        attempts += tuple(dataclasses.replace(a, escalated_bound=b) for a in sub.attempts)
        if sub.best.ok:
            found.append(sub.best)
    return found, attempts


def _regularized(setup: _Setup, opts: HinfOptions, verified, attempts) -> tuple:
    """Step 3: ``(the regularized route's verified result or None, its attempt)``.

    Singular plants: when the LMI routes end more than the back-off above the
    lowest gamma_opt they found (the reduced LMIs' lift cannot follow the
    growth of X, Y in double precision, as on COMPleib NN3), or verify nothing,
    eps-regularized Riccati controllers (:mod:`workbench.synthesis.regularized`)
    may verify lower.
    """
    P, pl = setup.P, setup.pl
    gopts = [a.gamma_solver_min for a in attempts
             if a.gamma_solver_min is not None and np.isfinite(a.gamma_solver_min)]
    cur = min(verified, key=lambda r: r.gamma) if verified else None
    if opts.formulation == "regularized":
        want_reg, why = True, "formulation='regularized'"
    elif (opts.formulation == "auto" and opts.regularize and np.all(pl.D11 == 0)
          and riccati_regularity(P, setup.nmeas, setup.ncon)):
        want_reg = cur is None or (bool(gopts) and cur.gamma > opts.backoff * min(gopts))
        why = ("no LMI controller verified" if cur is None else
               f"singular plant: the best verified LMI controller ({cur.gamma:.6g}) is more than "
               f"the back-off above the lowest LMI gamma_opt ({min(gopts):.6g})" if want_reg else "")
    else:
        want_reg, why = False, ""
    if not want_reg:
        return None, ()
    reg, tried = regularized_result(P, setup.pl0, pl.D22, setup.nmeas, setup.ncon, backoff=opts.backoff,
                                    upper=None if cur is None else cur.gamma, t0=setup.t0, why=why)
    ok = reg is not None and reg.ok
    rec = Attempt(realization="balanced", formulation="regularized", status=OPTIMAL if ok else VERIFICATION_FAILED,
                  error=None if reg is not None else "no regularized controller verified", verified=bool(ok),
                  gamma=None if reg is None else reg.gamma, regularized_scan=tried)
    return (reg if ok else None), (rec,)


def _failure(setup: _Setup, opts: HinfOptions, attempts):
    """The result when no attempt produced a controller."""
    last = attempts[-1] if attempts else Attempt(realization="", formulation="", status=SOLVER_ERROR, error="no attempt")
    status = INFEASIBLE if all(a.status == INFEASIBLE for a in attempts) else last.status
    if status in SOLUTION_PRESENT:
        status = SOLVER_ERROR
    what = "; ".join(f"{a.realization}: {a.status}" + (f" ({a.error})" if a.error else "") for a in attempts)
    reason = (f"LMI synthesis failed on every realization tried [{what}]. "
              + ("The LMIs are infeasible: check that (A, B2) is stabilizable and (C2, A) detectable, "
                 "or raise options bound=." if status == INFEASIBLE
                 else "Try precondition=True, a different omega0=, or a better-scaled P."))
    return build_result(setup.P, None, setup.nmeas, setup.ncon, gamma_lmi=np.nan, gamma_solver_min=np.nan,
                        backoff=opts.backoff, status=status, reason=reason, method="lmi", t0=setup.t0,
                        solver_stats={"solver": opts.solver, "attempts": tuple(attempts)}, preconditioning={})


def controller_result(setup: _Setup, chain: SynthesisChain, plant: PartitionedPlant, variables, *,
                      gamma_solver_min, gamma_lmi, stats, status, backoff):
    """Controller from an LMI solution in scaled coordinates, unscaled and verified.

    ``variables = (X, Y, Ah, Bh, Ch, Dh)`` of the SGC LMI for ``plant`` (the preconditioned,
    gamma-normalized plant, in the basis the solution is in), reconstructed by
    :func:`workbench.synthesis.lmi_sgc.reconstruct`, taken back through ``chain``
    (:meth:`workbench.synthesis.chain.SynthesisChain.controller`) and verified on P.
    ``gamma_solver_min`` and ``gamma_lmi`` are levels of P (the normalization undone).

    Returns the verified-or-not HinfResult (its attempts are the caller's to record), or None
    when the reconstruction is not finite.
    """
    Ak, Bk, Ck, Dk, cond_ixy = lmi_sgc.reconstruct(plant, *variables)
    stats["cond_I_minus_XY"] = cond_ixy
    K = chain.controller(Ak, Bk, Ck, Dk)
    if K is None:
        return None
    info = chain.info()
    pinfo, c = chain.preconditioning.info, chain.normalization.c
    gopt, glmi = gamma_solver_min, gamma_lmi
    head = (f"Riccati bisection feasible at {gopt:.6g} (gamma_solver_min; LMI stage 1 not needed)"
            if stats.get("stage1_status") == "riccati" else f"stage-1 minimum {gopt:.6g} (gamma_solver_min)")
    reason = (f"{head}, re-solved at gamma_lmi={glmi:.6g} "
              f"(backoff {backoff:g}); {stats.get('formulation', 'sgc')} LMIs, realization "
              f"'{pinfo['realization']}', omega0={pinfo['omega0']:.4g}, gamma normalization {c:.4g}")
    if stats.get("stage1_status") == OPTIMAL_INACCURATE:
        reason += "; the stage-1 minimum comes from an inaccurate solve (the certificate of K does not)"
    if stats.get("stage1_bound_active"):
        reason += ("; the compactness bound was active in stage 1 (singular problem: the "
                   "infimum is approached only by high-gain controllers)")
    if "stage2_fallback" in stats:
        reason += "; " + stats["stage2_fallback"]
    return build_result(setup.P, K, setup.nmeas, setup.ncon, gamma_lmi=glmi, gamma_solver_min=gopt, backoff=backoff,
                        status=status, reason=reason, method="lmi", t0=setup.t0, solver_stats=stats,
                        preconditioning=info)


def hinfsyn(P, nmeas, ncon, method="lmi", **options) -> HinfResult:
    """Dispatch to :func:`hinfsyn_lmi` (default) or :func:`hinfsyn_riccati`."""
    if method == "lmi":
        return hinfsyn_lmi(P, nmeas, ncon, **options)
    if method == "riccati":
        return hinfsyn_riccati(P, nmeas, ncon, **options)
    raise SystemShapeError(f"method must be 'lmi' or 'riccati', got {method!r}")
