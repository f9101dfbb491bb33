"""Tests for workbench.synthesis.central (the DGKF central controller route, ``central=True``)
and for the conditioning preference of the default route.

Tolerances used below, and why:

* ``gamma <= level * (1 + 1e-3)``: the verification rule (VERIFY_NORM_RTOL), re-checked here
  with an independent recomputation of the closed loop.
* the central controller against a published / certified optimum: its level is
  ``central_backoff`` (1.001) times the bisection's feasible end, which is within the
  bisection's rtol (1e-4) of the optimum, so ``gamma <= 1.001 * (1 + 1e-4) * optimum``
  and ``gamma >= gamma_lower`` (the certified infeasible end).
* the fastest closed-loop pole against ``trusted_pole_bound``: computed here from the
  eigenvalues of ``F_l(P, K)`` itself, not read from the result.
"""

import json
from types import SimpleNamespace

import control
import numpy as np
import pytest

from workbench.lti.norms import hinf_norm, is_stable, lft_lower
from workbench.problems.compleib import COMPLEIB_DIR, load_problem
from workbench.synthesis import central
from workbench.synthesis.chain import SynthesisChain
from workbench.synthesis.central import TRUSTED_POLE_RATIO, central_levels, trusted_pole_bound
from workbench.synthesis.strategy import CONDITIONING_GAMMA_RTOL, HinfOptions, hinfsyn_lmi, select_verified

REFERENCE = {e["name"]: e for e in json.loads((COMPLEIB_DIR / "reference.json").read_text())}


def _compleib(name):
    return load_problem(COMPLEIB_DIR / f"{name}.json")


def _independent(P, K, ny, nu):
    """(recomputed gamma, fastest closed-loop pole) of F_l(P, K), stability asserted."""
    CL = lft_lower(P, K, ny, nu)
    assert is_stable(CL)
    return hinf_norm(CL).value, float(np.max(np.abs(np.linalg.eigvals(CL.A))))


@pytest.mark.parametrize("name", ["HE5", "AC8"])
def test_central_route_verified_near_the_optimum_and_within_the_pole_bound(name):
    # HE5 and AC8 meet the Riccati assumptions with D11 = 0; SB10AD's verified optimum is
    # the COMPleib reference (1.765036, 1.616482)
    P, ny, nu = _compleib(name)
    ref = REFERENCE[name]["reference_gamma_upper"]
    res = hinfsyn_lmi(P, ny, nu, central=True)
    assert res.ok and res.method == "riccati_central", res.reason
    g, fastest = _independent(P, res.K, ny, nu)
    assert g == pytest.approx(res.gamma, rel=1e-9)
    assert g <= res.gamma_lmi * (1 + 1e-3)
    assert res.gamma_lmi == pytest.approx(1.001 * res.gamma_solver_min, rel=1e-12)
    assert res.gamma_lower <= g <= 1.001 * (1 + 1e-4) * ref * (1 + 1e-3)
    assert fastest <= trusted_pole_bound(P.A)
    assert res.closed_loop_fastest_pole == pytest.approx(fastest, rel=1e-9)
    # no SDP was solved: the only attempt is the central one
    assert [a.formulation for a in res.solver_stats.attempts] == ["central"]


def test_central_route_on_the_paper_plant(paper_plant):
    res = hinfsyn_lmi(paper_plant, 2, 1, central=True)
    assert res.ok and res.method == "riccati_central", res.reason
    g, fastest = _independent(paper_plant, res.K, 2, 1)
    assert res.gamma_lower <= g <= res.gamma_lmi * (1 + 1e-3)
    # within the back-off of the certified lower bound (bisection rtol 1e-4 on top)
    assert g <= 1.001 * (1 + 1e-4) * res.gamma_lower * (1 + 1e-3)
    assert fastest <= trusted_pole_bound(paper_plant.A)


def test_stiff_central_controller_is_refused_and_the_lmi_route_takes_over(monkeypatch):
    # a bound below the plant's own fastest pole refuses every level: the default route runs
    P, ny, nu = _compleib("HE5")
    monkeypatch.setattr(central, "TRUSTED_POLE_RATIO", 1e-3)
    res = hinfsyn_lmi(P, ny, nu, central=True)
    assert res.ok and res.method == "lmi"
    first = res.solver_stats.attempts[0]
    assert first.formulation == "central" and not first.verified
    levels = first.central_levels
    assert [t["backoff"] for t in levels] == list(central_levels(1.001))
    assert all(not t["accepted"] and "trusted" in t["why"] for t in levels)


@pytest.mark.parametrize("name, why", [("REA1", "Riccati assumptions")])
def test_central_route_does_not_apply_and_changes_nothing(name, why):
    # REA1: D21 rank deficient (singular); without ``regularize`` the central route has no
    # bisection to start from (with it, the regularized plant's central controller answers:
    # tests/synthesis/test_central_regularized.py). (D11 != 0 plants such as AC4 are answered by
    # the loop-shifted central controller: tests/synthesis/test_loop_shift.py)
    P, ny, nu = _compleib(name)
    res = hinfsyn_lmi(P, ny, nu, central=True, regularize=False)
    base = hinfsyn_lmi(P, ny, nu, central=False, regularize=False)
    assert res.ok and res.method == base.method == "lmi"
    assert res.gamma == base.gamma
    forms = [a.formulation for a in res.solver_stats.attempts]
    if why is None:
        assert "central" not in forms
    else:
        assert forms[0] == "central" and why in res.solver_stats.attempts[0].error


def test_central_options_are_validated():
    for bad in (0.5, float("nan"), "1.001"):
        with pytest.raises(ValueError, match="central_backoff"):
            HinfOptions(central_backoff=bad)
    assert central_levels(1.001) == (1.001, 1.003, 1.01, 1.03)
    assert central_levels(1.02) == (1.02, 1.03)


def test_trusted_pole_bound_is_relative_to_the_plant():
    assert trusted_pole_bound(np.diag([-1.0, -300.0])) == pytest.approx(300.0 * TRUSTED_POLE_RATIO)
    assert trusted_pole_bound(np.zeros((2, 2))) == pytest.approx(TRUSTED_POLE_RATIO)   # all poles at 0


def test_selection_prefers_a_trusted_controller_only_at_the_same_gamma():
    stiff = SimpleNamespace(gamma=1.0, closed_loop_fastest_pole=1e9)
    close = SimpleNamespace(gamma=1.0 + 0.5 * CONDITIONING_GAMMA_RTOL, closed_loop_fastest_pole=10.0)
    far = SimpleNamespace(gamma=1.0 + 2.0 * CONDITIONING_GAMMA_RTOL, closed_loop_fastest_pole=10.0)
    assert select_verified([stiff, close], 1e4) is close
    assert select_verified([stiff, far], 1e4) is stiff
    assert select_verified([far, stiff], 1e12) is stiff          # both trusted: lowest gamma


def test_ac11_controller_kept_where_the_verification_can_be_trusted():
    # The projected/reduced LMIs' controller for AC11 had closed-loop poles at -5.6e10 rad/s
    # (plant poles below 20 rad/s); the SGC LMIs on the same realization give a verified
    # controller within the trusted bound, and it must still meet COMPleib's 1.01 x reference.
    P, ny, nu = _compleib("AC11")
    res = hinfsyn_lmi(P, ny, nu)
    assert res.ok, res.reason
    g, fastest = _independent(P, res.K, ny, nu)
    assert fastest <= trusted_pole_bound(P.A)
    assert g <= 1.01 * REFERENCE["AC11"]["reference_gamma_upper"]


def _distorted(K, spread):
    """K in coordinates scaled by 10^(-spread..spread) (not powers of two): the same transfer
    matrix up to rounding, a realization whose loop the Hessenberg evaluation reads badly."""
    K = control.ss(K)
    t = 10.0 ** np.linspace(-spread, spread, K.nstates) * (1 + 0.1 * np.arange(K.nstates))
    return control.ss(K.A * t[None, :] / t[:, None], K.B / t[:, None], K.C * t[None, :], K.D)


def _response(K, w):
    A, B, C, D = (np.asarray(M, dtype=complex) for M in (K.A, K.B, K.C, K.D))
    return C @ np.linalg.solve(1j * w * np.eye(A.shape[0]) - A, B) + D


def test_loop_balanced_controller_keeps_the_transfer_matrix_and_repairs_the_evaluation():
    P, ny, nu = _compleib("HE5")
    K = hinfsyn_lmi(P, ny, nu, central=True).K
    Kd = _distorted(K, 8)
    CLd = lft_lower(P, Kd, ny, nu)
    before = central.evaluation_agreement(P, CLd, np.linalg.eigvals(CLd.A))[0]
    assert before > central.AGREEMENT_RTOL          # the premise: this realization fails the gate
    Kb = central.loop_balanced_controller(P, Kd, ny, nu)
    CLb = lft_lower(P, Kb, ny, nu)
    after = central.evaluation_agreement(P, CLb, np.linalg.eigvals(CLb.A))[0]
    # a well-scaled 16-state loop evaluates to ~1e-11 in double precision; 1e-8 leaves room
    assert after <= 1e-8
    # the controller's response is the undistorted one's to the rounding of the distortion itself
    rows = np.argmax(np.abs(Kd.C), axis=0)
    d = Kb.C[rows, np.arange(Kd.nstates)] / Kd.C[rows, np.arange(Kd.nstates)]
    assert np.array_equal(d, np.exp2(np.round(np.log2(d))))         # exact powers of two
    assert np.array_equal(Kb.A, Kd.A * d[None, :] / d[:, None]) and np.array_equal(Kb.D, Kd.D)
    for w in (0.0, 0.1, 1.0, 10.0, 100.0):
        G0, Gb = _response(K, w), _response(Kb, w)
        assert np.linalg.norm(Gb - G0) <= 1e-6 * max(np.linalg.norm(G0), 1e-300)


def test_gate_refusal_is_answered_by_the_loop_balanced_realization(monkeypatch):
    # Every central controller comes out of the chain in distorted coordinates: the gate refuses
    # each as built, and the route accepts the same controller at the first level once its
    # states are loop-balanced; the result is verified here independently of the route.
    P, ny, nu = _compleib("HE5")
    plain = SynthesisChain.controller
    monkeypatch.setattr(SynthesisChain, "controller",
                        lambda self, *parts: _distorted(plain(self, *parts), 8))
    res = hinfsyn_lmi(P, ny, nu, central=True)
    assert res.ok and res.method == "riccati_central", res.reason
    first = res.solver_stats.attempts[0].central_levels[0]
    assert first["accepted"] and first["loop_balanced"]
    assert first["evaluation_agreement"] > central.AGREEMENT_RTOL
    assert first["evaluation_agreement_loop_balanced"] <= central.AGREEMENT_RTOL
    g, fastest = _independent(P, res.K, ny, nu)
    assert g <= res.gamma_lmi * (1 + 1e-3)
    assert fastest <= trusted_pole_bound(P.A)
