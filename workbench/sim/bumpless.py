"""Bumpless transfer of Section 7 (latent tracking, Eq. 23/25, and reference
conditioning, Fig. 13), written for any number of plant inputs.

Section 7.2: one latent tracking loop per plant input. The latent
controller ``C_L`` (MRAC: ``C_L1`` with input ``x_ref``; H-infinity: the
LVDT channel) receives an extra input ``r1`` (one entry per plant input,
added to its tracking-channel inputs) and the loop forces its output to
track the active control (Eq. 25: ``u_L1 -> u_A - u_L2``).

Sampled-data form. The paper's triplet is static (``F_L = Q_L = 1``,
``T_L = 20``), and with the MRAC's ``C_L1 = T/R`` (high-frequency gain
``b_m/b ~ 3e7 /s``) the continuous loop ``T_L C_L1`` crosses over near
``5e8`` rad/s: no fixed-step explicit implementation of it is stable. The
loop is therefore closed on the one-step prediction of the latent output:
with ``u_L[k+1] = f + G r1[k]`` (``f`` the free prediction, ``G`` the
one-step gain of ``r1``, an ``m x m`` matrix), Eq. 23's static loop
``r1 = T_L (F_L u_target - Q_L u_L)`` evaluated at ``k+1`` gives

    (I + T_L Q_L G) r1 = T_L (F_L u_target - Q_L f),

solved each step (:func:`latent_tracking`); for ``T_L ||G|| >> 1`` it is
deadbeat (``u_L`` follows the target one sample later) and always stable
when the latent controller's zeros (here those of ``T``: -1.6, -100 rad/s)
are stable.

Targets: the loops track the control as applied to the valve (after
saturation and rate limit), extrapolated one step (the latent output answers
``r1`` one step later).

Reference conditioning: after the switch at ``t0`` the newly active
controller keeps receiving a decaying ``r1`` added to its input. The paper's
``r1(t0) e^{-lambda (t - t0)}`` (:func:`conditioning`) keeps the value but
cuts the rate of ``r1`` to ``-lambda r1(t0)``; since ``C_L1 = T/R`` has a
high-frequency gain of ~3e7/s this rate step alone kicks ``u`` (0.05 V per
step in Fig. 14's setting). The double-pole continuation
``r[k] = 2a r[k-1] - a^2 r[k-2]``, ``a = e^{-lambda h}`` has the same decay rate
``lambda`` but matches both ``r1(t0)`` and its rate; it also EXTRAPOLATES that
rate, ``r(t) = (r0 + (r0' + lambda r0)(t - t0)) e^{-lambda (t - t0)}``, which peaks
near ``r0'/(lambda e)``: after MRAC -> H-infinity hand-overs at |x_r| ~ 1-2 mm the
latent r_K's rate (~1 m/s) drove the H-infinity input to +-0.3 m and the loop out
of the stroke. The form is chosen per direction (``[bumpless]
conditioning_to_hinf`` / ``conditioning_to_mrac``, "exponential" or
"double_pole"): MRAC -> H-infinity defaults to the paper's exponential (then
``|r1| <= |r1(t0)|``), H-infinity -> MRAC to the double pole (the C_L1 kick above).
Both directions are handled (two sets of loops, Sec. 7.2 "doubled").

Observer hand-back (``[bumpless] handback = "observer"``, not in the paper). The latent loop
above keeps ``u_K`` on the applied control by a fictitious LVDT signal ``r_K``; at the hand-back
that signal is still in the controller's input and its conditioned decay is what the H-infinity
controller answers. The observer form instead keeps, while MRAC is active, a model ``delta`` (the
nominal plant, ZOH) of the part of the plant's state that is due to the control having been
MRAC's and not the H-infinity controller's:
``delta[k+1] = A delta + B (u_p - u_K)``, and feeds the controller the LVDT signal less that part,
``y1 - C delta``. The latent controller then runs on the measurements it would have seen had it been
in the loop (exactly so on the nominal plant): its state at the hand-back is the state it would
have had. This is the nominal loop "plant model + K" driven by the applied control, stable for
any MRAC stretch because K stabilizes the nominal plant. After the hand-back the remaining
difference is steered away, ``u_K = K(y1 - C delta, y2) + F delta + r_K``, ``delta[k+1] = (A + B F) delta
+ B r_K`` (:func:`handback_feedback`), where ``r_K`` is the applied control's jump at the hand-back
(``u_p - u_K`` of the last MRAC step) conditioned at the controller's OUTPUT,
``r_K(t0) e^{-lambda (t - t0)}``: it enters no controller state, and the difference model counts it
as applied control, so the identity with H-infinity alone's state holds throughout. Without that
output term the controller resumed with a step of up to 1.5 V (the rate limit's 1 V per step).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.signal import place_poles

__all__ = ["latent_tracking", "conditioning", "triplet_gains", "handback_feedback"]


def triplet_gains(bumpless_spec):
    """The static gains ``(F_L, T_L, Q_L)``; a dynamic triplet is rejected."""
    out = []
    for name in ("F_L", "T_L", "Q_L"):
        spec = getattr(bumpless_spec, name)
        if spec.zeros or spec.poles:
            raise ValueError(f"bumpless.{name}: the sampled-data latent loop supports static "
                             f"gains only (the paper's F_L = Q_L = 1, T_L = 20)")
        out.append(float(spec.gain))
    return tuple(out)


def latent_tracking(u_target, u_free, G, p, ops):
    """Latent tracking signal ``r1`` (one entry per plant input).

    Parameters
    ----------
    u_target : rows (m) - the active controller's output the latent one must
        match (Eq. 25: ``u_A - u_L2`` for the MRAC's ``C_L1``).
    u_free : rows (m) - predicted next latent output with ``r1 = 0``.
    G : one-step gain of ``r1`` on the latent output. For ``m = 1`` a row
        ``(1, B)`` (or a float); for ``m > 1`` a numpy ``(m, m)`` matrix.
    p : dict with ``F_L``, ``T_L``, ``Q_L`` (floats).

    Returns
    -------
    r1 : rows (m).
    """
    F, T, Q = p["F_L"], p["T_L"], p["Q_L"]
    rhs = T * (F * u_target - Q * u_free)
    if isinstance(G, np.ndarray) and G.ndim == 2 and G.shape[0] > 1:
        M = np.eye(G.shape[0]) + T * Q * G
        return ops.mv(np.linalg.inv(M), rhs)
    return rhs / (1.0 + T * Q * G)


def conditioning(r_prev, lam, h):
    """Reference conditioning ``r1(t0) e^{-lambda (t - t0)}``, advanced one step."""
    return r_prev * math.exp(-lam * h)



def handback_feedback(Ad, Bd, lam, h):
    """The feedback ``F`` on the difference model ``delta`` of the observer hand-back.

    Parameters
    ----------
    Ad, Bd : the nominal plant's ZOH matrices (``n x n``, ``n x 1``; :func:`~workbench.sim.plant.plant_discrete`).
    lam : rad/s, the rate at which the difference decays after the hand-back (``[bumpless] lambda``).
    h : s, the step.

    Returns
    -------
    F : ``(1, n)`` array.

    Notes
    -----
    ``Ad + Bd F`` has the eigenvalues of ``Ad`` with the one nearest 1 (the free integrator of
    Eq. 3) moved to ``e^{-lambda h}``: the MRAC's position offset is removed at the paper's
    conditioning rate, and the plant's own modes are left as they are (no control effort spent on
    them).
    """
    Ad, Bd = np.asarray(Ad, float), np.asarray(Bd, float)
    ev = np.linalg.eigvals(Ad)
    k = int(np.argmin(np.abs(ev - 1.0)))
    want = ev.copy()
    want[k] = math.exp(-lam * h)
    if np.min(np.abs(np.delete(ev, k) - want[k])) < 1e-9:     # place_poles needs distinct poles
        want[k] *= 1.0 - 1e-6
    return -place_poles(Ad, Bd, want).gain_matrix
