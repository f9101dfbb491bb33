r"""The certified lower bound on the optimal γ: the bracket ``[gamma_lower, gamma]`` of a result.

The Parrott bound (:func:`workbench.synthesis.result.parrott_lower_bound`) holds for any plant;
where the preconditioned plant meets the Riccati assumptions a γ bisection of the DGKF tests
(:func:`workbench.synthesis.dgkf.riccati_bracket`) raises it. :func:`riccati_start_level` is that
bisection on one realization, which the LMI route also uses as the level of its stage 2.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from workbench.synthesis import dgkf
from workbench.synthesis.precondition import precondition_plant
from workbench.synthesis.result import HinfResult, parrott_lower_bound

__all__ = ["riccati_start_level", "certified_lower_bound", "with_certified_bracket", "BRACKET_RTOL",
           "ILL_CONDITIONED_IXY"]


def riccati_start_level(pl_s):
    """The Riccati γ bisection on a preconditioned plant, or None where it cannot serve.

    :func:`workbench.synthesis.dgkf.riccati_bracket` when the plant meets
    :func:`workbench.synthesis.dgkf.riccati_assumptions` *in this realization* (the axis test
    is relative to ``||A||``, which a badly scaled realization inflates) and the bisection
    ends in a bracket (both ends finite); its upper end is a level the LMI can be solved at,
    its lower end a certificate.
    """
    ok, _ = dgkf.riccati_assumptions(pl_s.A, pl_s.B1, pl_s.B2, pl_s.C1, pl_s.C2, pl_s.D12, pl_s.D21)
    if not ok:
        return None
    br = dgkf.riccati_bracket(pl_s.A, pl_s.B1, pl_s.B2, pl_s.C1, pl_s.C2, pl_s.D11, pl_s.D12, pl_s.D21, 1.0)
    return br if br.ok else None



#: Relative slack above which the solver's minimum counts as inconsistent with the bracket.
BRACKET_RTOL = 1e-3
#: cond(I − XY) above which the LMI reconstruction is reported as badly conditioned.
ILL_CONDITIONED_IXY = 1e8


def certified_lower_bound(P, pl0, nmeas, ncon, upper, brackets=None):
    """The best certified lower bound on the optimal γ: ``(value, method, note, riccati upper)``.

    The Parrott bound (:func:`workbench.synthesis.result.parrott_lower_bound`, valid for any
    plant), raised by a Riccati γ bisection (:func:`workbench.synthesis.dgkf.riccati_bracket`)
    where the plant meets the Riccati assumptions (:func:`workbench.synthesis.dgkf.riccati_assumptions`,
    checked in the realization the bisection runs in: :func:`riccati_start_level`).
    ``brackets``: bisections already run by the synthesis (one per realization it tried);
    without them the balanced and the diagonally scaled realizations are bisected (the
    optimum does not depend on the realization, the rounding of the AREs does). The largest
    certified end that is not above the verified ``upper`` is kept.
    """
    parrott, wp = parrott_lower_bound(P, nmeas, ncon)
    lower, method = parrott, "parrott"
    notes = [f"Parrott bound {parrott:.6g} (at {wp:.3g} rad/s)"]
    if parrott > upper * (1 + 1e-6):
        # no controller beats a true bound, so one above the verified γ is rounding: next to a
        # j-axis pole of P that u and y see (the two-mass spring's rigid-body mode at s = 0,
        # D-scaled: 111 at ω = 1e-9 rad/s where ||P(jω)|| is 2.5e14, against a verified 0.946)
        # P11 is huge and U⊥^H P11 is noise
        lower, method = 0.0, "none"
        notes[-1] += (f" discarded: above the verified {upper:.6g} (the response at {wp:.3g} rad/s is "
                      "not accurate enough for it, next to a pole on the imaginary axis)")
    ric_upper = np.nan
    brs = [b for b in (brackets or []) if b is not None]
    if not brs:
        for real in ("balanced", "scaled"):
            ps, _, _, _ = precondition_plant(pl0, real, None)
            br = riccati_start_level(ps)
            if br is not None:
                brs.append(br)
    if not brs:
        ok, why = dgkf.riccati_assumptions(pl0.A, pl0.B1, pl0.B2, pl0.C1, pl0.C2, pl0.D12, pl0.D21)
        notes.append(f"no Riccati bound: {why or 'the bisection gave no bracket'}")
        return lower, method, "; ".join(notes), ric_upper
    good = [b for b in brs if b.lower <= upper * (1 + 1e-6)]
    for b in brs:
        if b not in good:
            notes.append(f"Riccati bisection discarded: its certified end {b.lower:.6g} is above the verified "
                         f"{upper:.6g} (the ARE tests were not reliable in that realization)")
    if good:
        best = max(good, key=lambda b: b.lower)
        if best.lower > lower:
            lower, method = best.lower, "riccati"
            ric_upper = best.upper
            notes.append(f"Riccati bisection: infeasible at {best.lower:.6g} ({best.lower_why}), "
                         f"feasible at {best.upper:.6g}" + (f"; {best.note}" if best.note else ""))
    return lower, method, "; ".join(notes), ric_upper


def with_certified_bracket(P, pl0, nmeas, ncon, res: HinfResult, brackets=None) -> HinfResult:
    """``res`` with ``gamma_lower`` (:func:`certified_lower_bound`, reusing ``brackets``) and a
    ``bounds_note`` that says whether the solver's own minimum ``gamma_solver_min`` is
    consistent with the bracket ``[gamma_lower, gamma]`` (the reason gains the note when it is not)."""
    lower, method, note, _ = certified_lower_bound(P, pl0, nmeas, ncon, res.gamma, brackets=brackets)
    g, gs = res.gamma, res.gamma_solver_min
    cond = res.solver_stats.cond_I_minus_XY
    trouble = []
    if np.isfinite(gs) and gs > g * (1 + BRACKET_RTOL):
        trouble.append(f"the solver's minimum {gs:.6g} is above what the verified controller achieves "
                       f"({g:.6g}): the stage-1 value is not trustworthy")
    if np.isfinite(gs) and gs < lower * (1 - BRACKET_RTOL):
        trouble.append(f"the solver's minimum {gs:.6g} is below the certified lower bound {lower:.6g}: "
                       "the stage-1 value is not trustworthy")
    if cond is not None and np.isfinite(cond) and cond > ILL_CONDITIONED_IXY:
        trouble.append(f"the controller reconstruction was badly conditioned (cond(I - XY) = {cond:.2e})")
    head = (f"certified bracket on the optimum [{lower:.6g}, {g:.6g}] (lower: {method}; upper: the verified "
            f"controller)")
    full = "; ".join([head] + trouble + [note])
    reason = res.reason + ("; " + "; ".join(trouble) + "; " + head if trouble else "")
    return dataclasses.replace(res, gamma_lower=float(lower), gamma_lower_method=method, bounds_note=full,
                               reason=reason)
