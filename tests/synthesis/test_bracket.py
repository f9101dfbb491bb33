"""Honest bounds on the H∞ optimum: ``gamma_lower`` is certified, the
solver's own minimum is flagged when it is inconsistent with the bracket.

The DC-motor mixed-sensitivity problem (speed loop, W1 with a near-integrator 1/(s + 1e-8))
reproduces what was reported: the LMI stage-1 minimum is ~200 while the verified controller
achieves ~10.06. Independent evidence for the bracket: SLICOT SB10AD (slycot) asked for a
controller at a *fixed* γ (``job=4``, no bisection) refuses one just below ``gamma_lower``
and gives one just above the achieved γ; and the Parrott bound, recomputed here on a dense
grid from the frequency response alone, does not exceed ``gamma_lower``.
"""

from __future__ import annotations

import math
import warnings
from pathlib import Path

import control
import numpy as np
import pytest
from scipy.optimize import brentq

from workbench.analysis.dk import dk_iteration
from workbench.design.model import load
from workbench.lti.freq import frequency_response
from workbench.problem import problem
from workbench.synthesis import hinfsyn_lmi
from workbench.synthesis.bracket import certified_lower_bound
from workbench.synthesis import dgkf
from workbench.synthesis.dgkf import gamma_test, riccati_assumptions
from workbench.synthesis.partition import partition_plant

DESIGNS = Path(__file__).resolve().parents[2] / "designs"


def dc_motor_plant(eps=1e-8):
    """z1 = W1 e, z2 = W2 u, y = e = w − G u; G voltage -> speed of a DC motor."""
    s = control.tf("s")
    J, b, K, R, L = 0.01, 0.1, 0.01, 1.0, 0.5
    G = control.ss(K / ((J * s + b) * (L * s + R) + K ** 2))
    W1 = control.ss((s / 2 + 1) / (s + eps))
    W2 = control.ss(control.tf([0.05, 1], [0.001, 1]))
    G.input_labels, G.output_labels = ["u"], ["yg"]
    W1.input_labels, W1.output_labels = ["e"], ["z1"]
    W2.input_labels, W2.output_labels = ["u"], ["z2"]
    sj = control.summing_junction(inputs=["w", "-yg"], output="e")
    return control.interconnect([G, W1, W2, sj], inplist=["w", "u"], outlist=["z1", "z2", "e"])


def _sb10ad_at(P, gamma):
    """SB10AD's controller at the fixed level gamma (job=4), or None when it refuses."""
    slycot = pytest.importorskip("slycot")
    A, B, C, D = (np.asarray(x, float) for x in (P.A, P.B, P.C, P.D))
    try:
        out = slycot.sb10ad(A.shape[0], B.shape[1], C.shape[0], 1, 1, gamma, A, B, C, D, job=4)
    except Exception:  # noqa: BLE001 - slycot raises on "no controller at this gamma"
        return None
    return out


@pytest.fixture(scope="module")
def dc_result():
    # the LMI route (central=False): its stage-1 minimum is what the bracket must flag; the
    # default route answers this D11 != 0 plant (W1(inf) = 1/2) with the loop-shifted central
    # controller (test_default_route_is_the_loop_shifted_central_controller)
    P = dc_motor_plant()
    return P, hinfsyn_lmi(P, 1, 1, central=False)


def test_default_route_is_the_loop_shifted_central_controller(dc_result):
    """The default route on the DC motor (D11 != 0): the loop-shifted central controller,
    verified, inside the certified bracket [10.0303, ...] and not above the LMI route's γ
    (10.0640; the central controller sits at 1.001 × the bisection's feasible end)."""
    P, lmi = dc_result
    r = hinfsyn_lmi(P, 1, 1)
    assert r.ok and r.method == "riccati_central"
    lo, hi = r.gamma_bracket
    assert r.gamma_lower_method == "riccati" and 0 < lo <= r.gamma == hi
    assert r.gamma <= lmi.gamma
    assert _sb10ad_at(P, r.gamma * (1 + 2e-3)) is not None


def test_dc_motor_bracket_is_consistent_and_certified(dc_result):
    P, r = dc_result
    assert r.ok
    lo, hi = r.gamma_bracket
    assert r.gamma_lower_method == "riccati"
    assert 0 < lo <= hi == r.gamma
    assert hi <= 1.01 * lo                      # a narrow bracket: 10.030 .. 10.064
    # the solver's own minimum is far above what the controller achieves, and the result says so
    assert r.gamma_solver_min > 5 * r.gamma
    assert "not trustworthy" in r.bounds_note and "not trustworthy" in r.reason
    # independent: SB10AD refuses a controller just below the certified lower end ...
    assert _sb10ad_at(P, lo * (1 - 2e-3)) is None
    # ... and gives one above the achieved level
    assert _sb10ad_at(P, hi * (1 + 2e-3)) is not None


def test_parrott_part_is_below_the_certified_bound(dc_result):
    """The Parrott bound, recomputed from the frequency response on a dense grid: each point
    is a bound on every controller, so it may not exceed gamma_lower (nor gamma)."""
    P, r = dc_result
    w = np.concatenate([[0.0], np.logspace(-10, 6, 3000)])
    F = frequency_response(P, w)
    vals = []
    for M in F:
        P11, P12 = M[:2, :1], M[:2, 1:]
        U, _, _ = np.linalg.svd(P12)
        vals.append(np.linalg.norm(U[:, 1:].conj().T @ P11, 2))
    assert max(vals) <= r.gamma_lower * (1 + 1e-9)
    assert max(vals) > 0.99 * r.gamma_lower      # and here it is nearly tight (10.01 vs 10.03)


def test_no_riccati_certificate_when_the_assumptions_fail():
    """A position loop (the motor's integrator, not driven by w) violates the jω-axis rank
    condition: the Riccati tests are no certificates there, only the Parrott bound is used."""
    s = control.tf("s")
    G = control.ss(10 / (s * (0.05 * s + 1)))
    W1 = control.ss((s / 2 + 1) / (s + 1e-6))
    W2 = control.ss(control.tf([1, 0.1], [0.01, 1]))
    G.input_labels, G.output_labels = ["u"], ["yg"]
    W1.input_labels, W1.output_labels = ["e"], ["z1"]
    W2.input_labels, W2.output_labels = ["u"], ["z2"]
    sj = control.summing_junction(inputs=["w", "-yg"], output="e")
    P = control.interconnect([G, W1, W2, sj], inplist=["w", "u"], outlist=["z1", "z2", "e"])
    pl = partition_plant(P, 1, 1)
    ok, why = riccati_assumptions(pl.A, pl.B1, pl.B2, pl.C1, pl.C2, pl.D12, pl.D21)
    assert not ok and "imaginary axis" in why
    r = hinfsyn_lmi(P, 1, 1)
    assert r.ok and r.gamma_lower_method == "parrott"
    assert 0 < r.gamma_lower <= r.gamma


def test_gamma_test_agrees_with_sb10ad_on_a_regular_plant(dc_result):
    """Above SB10AD's optimum the test says feasible; well below, infeasible."""
    P, r = dc_result
    pl = partition_plant(P, 1, 1)
    args = (pl.A, pl.B1, pl.B2, pl.C1, pl.C2, pl.D11, pl.D12, pl.D21)
    assert gamma_test(*args, 1.01 * r.gamma)[0] == "feasible"
    assert gamma_test(*args, 0.9 * r.gamma_lower)[0] == "infeasible"


def test_gamma_opt_is_a_deprecated_alias(dc_result):
    _, r = dc_result
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        assert r.gamma_opt == r.gamma_solver_min
    assert any(issubclass(x.category, DeprecationWarning) for x in rec)



def _one_state_optimum():
    """x' = -x + w1 + u, z = [x; u], y = x + w2. Both AREs are the scalar q X^2 - 2 X + 1 = 0
    (q = 1/gamma^2 - 1), stabilizing root X = (1 - sqrt(1 - q)) / q (1/2 at q = 0), and X = Y;
    the coupling rho(XY) < gamma^2 is X < gamma. gamma* solves X(gamma) = gamma (brentq, 1e-14):
    sqrt(3) - 1, which SB10AD reproduces (0.73205081)."""
    def X(g):
        q = 1 / g ** 2 - 1
        return 0.5 if q == 0 else (1 - math.sqrt(1 - q)) / q
    return brentq(lambda g: X(g) - g, 1 / math.sqrt(2) + 1e-12, 2.0, xtol=1e-14)


ONE_STATE = control.ss([[-1.0]], [[1.0, 0.0, 1.0]], [[1.0], [0.0], [1.0]],
                       [[0.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, 1.0, 0.0]])


def test_certified_lower_bound_is_below_the_closed_form_one_state_optimum():
    g_star = _one_state_optimum()
    assert g_star == pytest.approx(math.sqrt(3) - 1, rel=1e-12)
    pl0 = partition_plant(ONE_STATE, 1, 1)
    lower, method, note, _ = certified_lower_bound(ONE_STATE, pl0, 1, 1, 1.01 * g_star)
    # a bound: never above the optimum; at least the Parrott bound (here 1/sqrt(2), the DC value
    # of the state-feedback part)
    assert lower <= g_star * (1 + 1e-9) and "Parrott bound 0.707107" in note
    assert lower >= 1 / math.sqrt(2) * (1 - 1e-9)
    # an upper bound below what a bisection certified discards that bisection (0.985 g* = 0.7211:
    # above the Parrott bound 0.7071, below the bisection's certified end ~g*)
    lower2, method2, note2, _ = certified_lower_bound(ONE_STATE, pl0, 1, 1, 0.985 * g_star)
    assert method2 == "parrott" and lower2 <= g_star and "bisection discarded" in note2
    # and one below the Parrott bound (no controller reaches it, so a verified γ there means the
    # bound's evaluation is wrong) discards the Parrott value too: nothing is claimed
    lower3, method3, note3, _ = certified_lower_bound(ONE_STATE, pl0, 1, 1, 0.5 * g_star)
    assert method3 == "none" and lower3 == 0.0 and "discarded" in note3


def test_riccati_bracket_encloses_the_one_state_optimum():
    g_star = _one_state_optimum()
    pl = partition_plant(ONE_STATE, 1, 1)
    br = dgkf.riccati_bracket(pl.A, pl.B1, pl.B2, pl.C1, pl.C2, pl.D11, pl.D12, pl.D21, 1.0)
    # gamma = 1/sqrt(2) is a degenerate level (the X-ARE's root is double, the test says
    # "unknown"): both ends must still be verdicts, so the bracket encloses the closed-form
    # optimum and still closes to the bisection's rtol 1e-4 around it
    assert br.lower <= g_star <= br.upper
    assert br.upper - br.lower <= 1e-4 * br.upper
    assert "0.707107" in br.note


def test_lower_bound_never_above_the_verified_gamma_next_to_a_rigid_body_mode():
    """The two-mass spring's D-scaled plants (the complex-cover D-K's K steps) keep the
    rigid-body double pole at s = 0 that u and y see; at ω = 1e-9 rad/s ||P(jω)|| is 2.5e14 and
    the Parrott value U⊥^H P11 there is rounding (it read 111 against a verified γ of 0.946, so
    the "certified" bracket was inverted). Every K step's result: gamma_lower <= gamma (1e-9:
    the two are the same norm's rounding apart at most), the lower end a Riccati certificate."""
    results = []

    def synthesize(P, nmeas, ncon, **kw):
        results.append(hinfsyn_lmi(P, nmeas, ncon, **kw))
        return results[-1]

    prob = problem(load(DESIGNS / "two_mass_spring.toml"))
    dk_iteration(prob.P, prob.nmeas, prob.ncon, [(1, 1), (2, 2)], max_iter=2, final_adaptive=False,
                 synthesize=synthesize, fallback=None)
    assert len(results) == 2 and all(r.ok for r in results)
    for r in results:
        assert 0 <= r.gamma_lower <= r.gamma * (1 + 1e-9), r.bounds_note
    assert results[1].gamma_lower_method == "riccati"
