"""The guard against a degrading H-infinity and the engagement gate (sim/supervisor.py guard_step,
``[supervisor] hinf_guard`` / ``engage_gate``): the decision rules on hand-made rows, and the
closed loop on a plant beyond the model where H-infinity alone grows into a saturated
oscillation."""

from dataclasses import replace

import numpy as np
import pytest

from workbench.artefacts import statespace_from_dict
from workbench.design.model import from_dict, load
from workbench.design.scenarios import DisturbanceSpec, JumpSpec, TruthComponent, TruthSpec
from workbench.errors import DesignError
from workbench.sim import Scenario, engine, simulate_batch
from workbench.sim.ops import NUMPY, CasadiOps
from workbench.sim.engage import UNSTABLE_M2
from workbench.sim.supervisor import (ABORT_AFTER_S, GUARD_TIME_S, SEVERE, degradation_onset, estimator_data,
                                      guard_step, handover_reach, performance_step, since_jump_record, supervisor_step)
from workbench.tune import scenarios as tune_scenarios
from workbench.tune.controller import controller_dict
from workbench.tune.relaxed import RelaxedOps

E1, E2 = 2e-5, 3.5e-5
P = dict(pm_a=0.99, h=5e-4, e1=E1, e2=E2, e_scale=1e-5, guard=True, gate=True, g_ratio2=1.0, g_settle=0.1,
         g_margin2=0.81, g_a=1.0, g_conv=0.02, pm_settle=0.25)     # g_a = 1: the slow mean squares stay as given



# the tuned design these reproducers were found on (before its G_m zeros moved to -1.2 / -130 rad/s and the
# observer hand-back and engage_stroke were switched on): the shipped design's G_m isolates the 20 Hz delay
# case from 6 s at 1.040, not below 1 (docs/reference_model_zeros.md), and takes other switching paths
TUNED_BEFORE = "benchmarks/cases/zhang2005_tuned_before_observer.toml"

def _r(v):
    return np.array([[float(v)]])


def _step(*, sigma=0.0, sigma_next=0.0, e_max_prev=1e-5, e_max=1e-5, run=1e-5, rho_h=4.0, rho_slow=None, pred=0.1,
          g_h=0.2, g_on=0.0, g_lock=0.0, rob=1.0, jump=0.0, lock=1.0, g_t=10.0, moved=0.0, g_cv=1.0, sat=0.0,
          g_sr=0.0, g_sw=0.0, pay=1.0, m2=0.0, g_q=None, c_x=0.0, c_z=0.0, pm_t=1.0, params=None, live=None,
          extra=None, ops=NUMPY):
    """One guard_step with the monitor's mean squares giving rho_H = rho_h, the guard's slow ones
    rho_slow (default rho_h) and the prediction's mean square already at pred^2 (so rho_M = pred^2
    for a unit z''); the estimate moved by ``moved`` (relative) since the last window end. ``live``:
    ``(qh, g_qp, g_lx, g_lz)`` of ``abort_predicted``; ``extra``: further rows of ``s``; ``ops``: the
    operation set (a smooth :class:`CasadiOps` for the relaxed tuning model's counterpart)."""
    rho_slow = rho_h if rho_slow is None else rho_slow
    th = np.ones((3, 1))
    s = {"sigma": _r(sigma), "e_max": _r(e_max_prev), "g_h": _r(g_h), "g_on": _r(g_on), "g_lock": _r(g_lock),
         "g_m": _r(pred ** 2), "g_x2": _r(rho_slow), "g_z2": _r(1.0),
         "g_t": _r(g_t), "g_sr": _r(g_sr), "g_sw": _r(g_sw), "g_th": th + np.array([[0.0], [moved], [0.0]]),
         "g_cv": _r(g_cv), "g_q": _r(rho_slow if g_q is None else g_q), "g_cx": _r(c_x), "g_cz": _r(c_z),
         "g_wx": _r(0.0), "g_wz": _r(0.0), "g_wq": _r(1e3)}
    s.update({k: np.asarray(v, float).reshape(-1, 1) for k, v in (extra or {}).items()})
    qh = None
    if live is not None:
        qh = _r(live[0])
        s.update(g_qp=_r(live[1]), g_lx=_r(live[2]), g_lz=_r(live[3]))
    pm = {"pm_x": _r(rho_h), "pm_z": _r(1.0), "pm_lock": _r(lock), "pm_q": _r(rho_h), "pm_t": _r(pm_t)}
    args = [s, pm, _r(sigma_next), _r(e_max), _r(run), _r(jump), _r(rob), _r(1.0), _r(1.0), _r(pred), _r(sat),
            _r(0.0), th, _r(pay), _r(m2)]
    if ops is not NUMPY:            # the same rows as casadi matrices
        dm = ops.ca.DM
        args = [{k: dm(v) for k, v in a.items()} if isinstance(a, dict) else dm(a) for a in args]
        qh = None if qh is None else dm(qh)
    rows, lk, sig = guard_step(*args, P if params is None else params, ops, qh=qh)
    rows = {k: (float(v[0, 0]) if v.shape[0] == 1 else np.asarray(v, float)[:, 0]) for k, v in rows.items()}
    return rows, float(lk[0, 0]), float(sig[0, 0])


def test_guard_fires_on_a_degraded_hinf_with_an_identified_robust_plant_and_lifts_the_lockout():
    rows, lock, sig = _step()
    assert sig == 1.0 and lock == 0.0 and rows["g_on"] == 1.0
    # a severe fast ratio fires even while the slow mean squares lag below guard_ratio
    assert _step(rho_h=1.01 * SEVERE ** 2, rho_slow=1.0)[2] == 1.0


@pytest.mark.parametrize("change", [dict(rho_h=0.8),              # H-inf isolates: nothing to guard
                                    dict(rho_slow=1.0),           # a swing of the fast ratio only
                                    dict(g_t=1.0),                # the slow mean squares still warming up
                                    dict(pred=3.0),               # the ideal MRAC predicted worse than H-inf
                                    dict(rob=0.0),                # the RST is not robustly stable
                                    dict(g_lock=1.0),             # a guard engagement already ended
                                    dict(g_h=0.05),               # degraded for less than guard_settle_s
                                    dict(moved=0.05),             # the estimate still moving in this window
                                    dict(g_cv=0.0),               # ... or in the last one
                                    dict(sat=1.0),                # saturated now (the LSE is frozen)
                                    dict(g_sw=1.0)])              # ... or in the last window
def test_guard_does_not_fire_when_a_condition_fails(change):
    _, lock, sig = _step(**change)
    assert sig == 0.0 and lock == 1.0


def test_a_severe_degradation_does_not_waive_the_converged_unsaturated_estimate():
    # the waiver engaged MRAC on the pre-jump estimate of an LSE frozen by saturation: 17 of 1024
    # default Monte Carlo draws ran into the stroke limit where H-inf alone did not
    severe = dict(rho_h=1.01 * SEVERE ** 2, g_h=0.03)      # a fifth of the settle time suffices when severe
    assert _step(**severe)[2] == 1.0
    assert _step(**dict(severe, sat=1.0))[2] == 0.0
    assert _step(**dict(severe, moved=0.05))[2] == 0.0
    assert _step(**dict(severe, rob=0.0))[2] == 0.0


def test_engage_check_needs_the_predicted_rst_to_pay_for_gate_and_guard():
    chk = dict(P, check=True)
    ok = dict(sigma_next=1.0, rho_h=0.5, pred=0.3, e_max_prev=1e-5, lock=0.0, params=chk)
    assert _step(**ok)[2] == 1.0
    assert _step(**dict(ok, pay=0.0))[2] == 0.0                 # the RST does not beat H-inf on the segment
    assert _step(params=chk, m2=1.0)[2] == 1.0                  # guard: predicted 1.0 < measured 4.0
    assert _step(params=chk, m2=5.0)[2] == 0.0                  # predicted worse than H-inf's measured ratio


def test_abort_margin_ends_an_engagement_worse_than_hinf_s_held_record():
    # H-inf's ratio held at the engagement: 0.5; abort_margin 1.02 (mean squares 1.0404); MRAC's
    # sums since the engagement c_x / c_z (this step's x'' = z'' = 1 added to both)
    on = dict(sigma=1.0, sigma_next=1.0, lock=0.0, g_q=0.5, pm_t=1.5, params=dict(P, abort2=1.02 ** 2))
    _, lock, sig = _step(**dict(on, c_x=0.5 * 1.05 * 1000 - 1, c_z=999.0))
    assert sig == 0.0 and lock == 1.0                       # worse than the record: out, locked
    _, lock, sig = _step(**dict(on, c_x=0.5 * 1.03 * 1000 - 1, c_z=999.0))
    assert sig == 1.0 and lock == 0.0
    assert _step(**dict(on, c_x=0.5 * 1.05 * 1000 - 1, c_z=999.0, pm_t=0.5))[2] == 1.0   # before ABORT_AFTER_S
    assert _step(**dict(on, c_x=0.5 * 1.05 * 1000 - 1, c_z=999.0, params=P))[2] == 1.0   # off unless set
    # under H-inf the record follows the smaller of the fast and slow ratios
    rows, _, _ = _step(rho_h=0.6, rho_slow=0.9, lock=0.0)
    assert rows["g_q"] == pytest.approx(0.6)


def test_abort_predicted_scales_hinf_s_record_by_the_change_of_its_prediction():
    # held record q_H = 0.5; H-inf's prediction 0.4 at the engagement and 0.2 now: the record it is
    # judged against is 0.5 x 0.2 / 0.4 = 0.25; abort_margin 1.02 (mean squares 1.0404). g_a = 1
    # keeps MRAC's slow mean squares as given: its ratio since the engagement is g_lx / g_lz.
    # The cumulative abort ((c_x + 1) / (c_z + 1) = 0.2: below both records) stays quiet throughout.
    on = dict(sigma=1.0, sigma_next=1.0, lock=0.0, g_q=0.5, pm_t=1.5, c_x=0.2 * 1001 - 1, c_z=1000.0,
              params=dict(P, abort2=1.02 ** 2))
    rows, lock, sig = _step(**on, live=(0.2, 0.4, 0.27, 1.0))     # 0.27 > 1.0404 x 0.25 = 0.260
    assert sig == 0.0 and lock == 1.0
    assert _step(**on, live=(0.2, 0.4, 0.25, 1.0))[2] == 1.0      # 0.25 < 0.260
    assert _step(**on, live=(0.4, 0.4, 0.27, 1.0))[2] == 1.0      # prediction unchanged: record 0.5
    assert _step(**dict(on, pm_t=0.5 * ABORT_AFTER_S), live=(0.2, 0.4, 0.27, 1.0))[2] == 1.0
    assert _step(**on, live=(UNSTABLE_M2, 0.4, 0.27, 1.0))[2] == 1.0   # no prediction: never aborts
    # under H-inf the prediction held for the next engagement follows qh, MRAC's mean squares are 0
    rows, _, _ = _step(rho_h=0.5, lock=0.0, params=on["params"], live=(0.3, 0.9, 5.0, 1.0))
    assert rows["g_qp"] == 0.3 and rows["g_lx"] == 0.0 and rows["g_lz"] == 0.0


def test_a_degraded_hinf_counts_as_a_jump_once_per_degraded_stretch():
    """``guard_reset`` (degradation_onset): H-inf active, degraded for longer than guard_settle_s
    with the slow ratio above guard_ratio^2 after its warm-up: 1 on the first such step only."""
    def onset(sigma=0.0, g_h=0.2, slow=4.0, g_t=10.0, g_rs=0.0):
        s = {"sigma": _r(sigma), "g_h": _r(g_h), "g_x2": _r(slow), "g_z2": _r(1.0), "g_t": _r(g_t), "g_rs": _r(g_rs)}
        o, rs = degradation_onset(s, P, NUMPY)
        return float(o[0, 0]), float(rs[0, 0])

    assert onset() == (1.0, 1.0)                       # fires and latches
    assert onset(g_rs=1.0) == (0.0, 1.0)               # once per stretch
    assert onset(g_h=0.0, g_rs=1.0) == (0.0, 0.0)      # the stretch ended: the latch clears
    assert onset(g_h=0.05)[0] == 0.0                   # shorter than guard_settle_s (0.1 here)
    assert onset(slow=0.9)[0] == 0.0                   # the slow ratio isolates
    assert onset(g_t=0.5 * GUARD_TIME_S)[0] == 0.0     # slow mean squares still warming up
    assert onset(sigma=1.0)[0] == 0.0                  # MRAC active: H-inf is not being measured


def test_engage_converged_needs_a_settled_estimate_unless_hinf_is_degraded():
    conv = dict(P, gate_conv=True)
    ok = dict(sigma_next=1.0, rho_h=0.5, pred=0.3, e_max_prev=1e-5, lock=0.0, params=conv)   # the gate passes
    assert _step(**ok)[2] == 1.0
    assert _step(**dict(ok, moved=0.05))[2] == 0.0        # still moving in this window (> guard_converged)
    assert _step(**dict(ok, g_cv=0.0))[2] == 0.0          # ... or in the last one
    assert _step(**dict(ok, sat=1.0))[2] == 0.0           # saturated: the LSE is frozen
    assert _step(**dict(ok, moved=0.05, params=P))[2] == 1.0   # off unless set
    # waived while H-inf is degraded: settled (g_h 0.2 > 0.1) and the slow ratio 4 > guard_ratio^2 = 1
    assert _step(**dict(ok, moved=0.05, rho_slow=4.0))[2] == 1.0
    assert _step(**dict(ok, moved=0.05, rho_slow=4.0, g_h=0.05))[2] == 0.0


def test_relock_move_lifts_a_lockout_once_the_estimate_moved_and_settled():
    # H-inf isolates (no guard), lockout set before (pm_lock 1 now and on the last step); the estimate
    # th = 1 (units of theta_s); relock_move 0.05
    rl = dict(P, relock=0.05)
    base = dict(rho_h=0.5, lock=1.0, params=rl)
    _, lock, _ = _step(**base, extra={"pm_lock": 1.0, "g_lt": [1.0, 1.0, 0.94]})   # moved 0.06 > 0.05
    assert lock == 0.0
    _, lock, _ = _step(**base, extra={"pm_lock": 1.0, "g_lt": [1.0, 1.0, 0.96]})   # 0.04: stays locked
    assert lock == 1.0
    _, lock, _ = _step(**dict(base, g_cv=0.0), extra={"pm_lock": 1.0, "g_lt": [1.0, 1.0, 0.94]})
    assert lock == 1.0                                                            # not settled yet
    # the step that sets the lockout holds the estimate it was set with (and does not lift it)
    rows, lock, _ = _step(**base, extra={"pm_lock": 0.0, "g_lt": [0.0, 0.0, 0.0]})
    assert lock == 1.0 and np.allclose(rows["g_lt"], 1.0)


def test_abort_since_jump_replaces_the_slow_record_by_hinf_s_ratio_since_a_recent_jump():
    """H-inf's record at the engagement is min(slow, fast) = min(0.36, 1.0) = 0.36 without the option: the
    slow mean squares still average the plant before the jump. With abort_since_jump and a jump 0.5 s
    ago, the plain ratio since it (sums 0.9 and 1.0 before this step, x'' = z'' = 1 on it: 1.9 / 2.0)
    replaces it; 2.5 s after the jump (> GUARD_TIME_S) the slow ratio is back; on the step of a detected
    jump the sums restart with this step's samples (1 / 1)."""
    aj = dict(P, abort_jump=True)
    base = dict(rho_h=1.0, rho_slow=0.36, sigma=0.0)
    rows, _, _ = _step(**base)
    assert rows["g_q"] == pytest.approx(0.36)
    rows, _, _ = _step(**base, params=aj, extra={"g_jx": 0.9, "g_jz": 1.0, "g_jt": 0.5})
    assert rows["g_q"] == pytest.approx(1.9 / 2.0) and rows["g_jt"] == pytest.approx(0.5 + P["h"])
    rows, _, _ = _step(**base, params=aj, extra={"g_jx": 0.9, "g_jz": 1.0, "g_jt": GUARD_TIME_S + 0.5})
    assert rows["g_q"] == pytest.approx(0.36)
    rows, _, _ = _step(**base, params=aj, jump=1.0, extra={"g_jx": 0.9, "g_jz": 1.0, "g_jt": 3.0})
    assert rows["g_q"] == pytest.approx(1.0) and rows["g_jx"] == rows["g_jz"] == pytest.approx(1.0)
    # under MRAC the sums hold (H-inf's record) and the held g_q is not touched
    rows, _, _ = _step(**dict(base, sigma=1.0, sigma_next=1.0), params=aj, g_q=0.5,
                       extra={"g_jx": 0.9, "g_jz": 1.0, "g_jt": 0.5})
    assert rows["g_q"] == pytest.approx(0.5) and rows["g_jx"] == pytest.approx(0.9)


def test_since_jump_record_and_estimator_data_on_their_own():
    r = lambda v: np.array([[float(v)]])
    rec, rows = since_jump_record({"g_jx": r(3.0), "g_jz": r(2.0), "g_jt": r(0.1)}, r(0.0), r(0.0), r(2.0), r(1.0),
                                  r(0.7), 5e-4, NUMPY)
    assert rec[0, 0] == pytest.approx((3.0 + 4.0) / (2.0 + 1.0))
    # no H-inf sample since the jump yet (z sum 0): the slow ratio stays
    rec, _ = since_jump_record({"g_jx": r(0.0), "g_jz": r(0.0), "g_jt": r(0.1)}, r(0.0), r(1.0), r(2.0), r(1.0),
                               r(0.7), 5e-4, NUMPY)
    assert rec[0, 0] == pytest.approx(0.7)
    # the estimator's data: unsaturated degraded steps count, saturated ones do not, a stretch's end resets
    assert estimator_data(r(0.2), r(1.0), r(0.0), 5e-4, NUMPY)[0, 0] == pytest.approx(0.2005)
    assert estimator_data(r(0.2), r(1.0), r(1.0), 5e-4, NUMPY)[0, 0] == pytest.approx(0.2)
    assert estimator_data(r(0.2), r(0.0), r(0.0), 5e-4, NUMPY)[0, 0] == 0.0


def test_guard_data_s_accepts_a_saturating_loop_s_estimate_made_on_enough_data():
    """Saturation in the last window (g_sw = 1) refuses the guard's engagement; with guard_data_s = 0.5
    it is accepted once the estimator ran 0.6 s unsaturated in this degraded stretch, and still refused
    after 0.3 s (a frozen pre-jump estimate has none); an unsettled estimate is refused either way."""
    gd = dict(P, g_data=0.5)
    _, _, sig = _step(g_sw=1.0)
    assert sig == 0.0
    _, _, sig = _step(g_sw=1.0, params=gd, extra={"g_nd": 0.6})
    assert sig == 1.0
    _, _, sig = _step(g_sw=1.0, params=gd, extra={"g_nd": 0.3})
    assert sig == 0.0
    _, _, sig = _step(g_sw=1.0, g_cv=0.0, params=gd, extra={"g_nd": 0.6})
    assert sig == 0.0
    rows, _, sig = _step(params=gd, extra={"g_nd": 0.0})      # no saturation: the paper-side rule, unchanged
    assert sig == 1.0 and rows["g_nd"] == pytest.approx(P["h"])


def test_handover_reach_bounds_the_double_pole_continuation():
    """The bound on |r_M| over the conditioning started at the switch, against the recurrence
    r[n] = 2a r[n-1] - a^2 r[n-2] iterated 20 000 steps (10 s at h = 0.5 ms, lambda = 10: e^{-100}
    left); the bound must hold, and within 1 + 1/(e lambda h) of the iterated peak (its two terms
    each at most that peak's size times those factors)."""
    lam, h = 10.0, 5e-4
    a = np.exp(-lam * h)
    for r0, rp in ((2e-3, 1.5e-3), (-1.91e-3, -6.9e-3), (4e-3, 4e-3), (0.0, -1e-3), (1e-3, 1e-3 / a)):
        r = [rp, r0]
        for _ in range(20000):
            r.append(2 * a * r[-1] - a * a * r[-2])
        peak = max(abs(x) for x in r[1:])
        bound = float(handover_reach(_r(r0), _r(rp), lam * h, True, NUMPY)[0, 0])
        assert peak <= bound * (1 + 1e-12)
        assert bound <= peak * (1 + 1 / (np.e * lam * h)) + 1e-15
    assert float(handover_reach(_r(-3e-3), _r(1.0), lam * h, False, NUMPY)[0, 0]) == pytest.approx(3e-3)


def test_guard_data_s_engages_out_of_saturation_only_on_a_calm_handover():
    """guard_data_s's engagement (saturated windows, enough data) also needs the hand-over's reach
    below g_hand: r_M moving at 1 m/s (0.5 mm per 0.5 ms step) reaches ~37 mm and is refused, the
    same r_M at rest (reach 3 mm) passes; an unsaturated engagement is not subject to the test."""
    gd = dict(P, g_data=0.5, g_hand=0.01, g_lamh=10.0 * P["h"], g_dpole=True)
    _, _, sig = _step(g_sw=1.0, params=gd, extra={"g_nd": 0.6, "rM": 2.5e-3, "rM_now": 3e-3})
    assert sig == 0.0
    _, _, sig = _step(g_sw=1.0, params=gd, extra={"g_nd": 0.6, "rM": 3e-3, "rM_now": 3e-3})
    assert sig == 1.0
    _, _, sig = _step(params=gd, extra={"g_nd": 0.6, "rM": 2.5e-3, "rM_now": 3e-3})
    assert sig == 1.0


def test_a_guard_engagement_that_ends_locks_the_guard_until_a_jump():
    rows, _, sig = _step(sigma=1.0, sigma_next=0.0, g_on=1.0, lock=0.0)
    assert sig == 0.0 and rows["g_lock"] == 1.0 and rows["g_on"] == 0.0
    rows, _, _ = _step(g_lock=1.0, jump=1.0, rho_h=0.5)
    assert rows["g_lock"] == 0.0


def test_gate_passes_only_confident_engagements_that_pay():
    ok = dict(sigma_next=1.0, rho_h=0.5, pred=0.3, e_max_prev=1e-5, lock=0.0)   # rho_M 0.09 < 0.81 x 0.5
    assert _step(**ok)[2] == 1.0
    assert _step(**dict(ok, e_max_prev=3e-5))[2] == 0.0                         # one window below e1 only
    assert _step(**dict(ok, pred=0.65))[2] == 0.0                               # 0.4225 > 0.81 x 0.5


def test_the_options_need_the_performance_monitor():
    raw = load("designs/zhang2005.toml").raw
    bad = dict(raw, supervisor=dict(raw["supervisor"], hinf_guard=True))
    with pytest.raises(DesignError, match="supervisor.hinf_guard.*performance_monitor"):
        from_dict(bad)


def test_the_paper_design_has_both_options_off():
    sup = load("designs/zhang2005.toml").supervisor
    assert not sup.hinf_guard and not sup.engage_gate


@pytest.fixture(scope="module")
def K():
    return statespace_from_dict(controller_dict(load("designs/zhang2005.toml")))


@pytest.mark.slow   # three compiled libraries on a fresh cache (~1 min)
def test_where_hinf_alone_amplifies_on_a_delay_the_guard_switches_and_the_hybrid_isolates(K):
    """A 0.78 ms transport delay (Pade 3) as truth plant, a 20 Hz sine, and at 3 s a jump to
    (1.4 a1, 0.6 a2, 1.4 b): H-inf alone amplifies (RMS ratio > 1.2) without saturating. The
    error supervisor is kept out (e1 = 1e-7: the identification error never falls below it on a
    plant beyond the model class), so only the guard can engage MRAC; after it has, the hybrid
    isolates (ratio < 1 over the last 3 s)."""
    d = load("designs/zhang2005_recommended.toml")
    d = replace(d, supervisor=replace(d.supervisor, e1=1e-7, e2=2e-7))
    sc = _delay_case(d, [1.4, 0.6, 1.4], 15.0)
    off = replace(d, supervisor=replace(d.supervisor, hinf_guard=False))
    h = simulate_batch(d, [sc], controller=K, mode="hinf", backend="auto")[0]
    g = simulate_batch(d, [sc], controller=K, mode="hybrid", backend="auto")[0]
    n = simulate_batch(off, [sc], controller=K, mode="hybrid", backend="auto")[0]

    # the last 3 s: after the guard's engagement
    assert h.ok and _late(h, 12.0) > 1.2 and h.metrics["saturation_time_s"] == 0.0
    assert not n.metrics["switch_times_s"]                     # without the guard: H-inf throughout
    assert g.ok and g.metrics["switch_times_s"] and 3.0 < g.metrics["switch_times_s"][0] < 12.0
    assert _late(g, 12.0) < 1.0
    # the engagement's transient moves the stroke from 0.43 to 0.58 mm here (1 % of the 50 mm
    # limit): bounded at twice H-inf's, not claimed equal
    assert np.nanmax(np.abs(g.series["x_r"])) < 2.0 * np.nanmax(np.abs(h.series["x_r"]))


def _sup(es, we, e1=2e-5, e2=3.5e-5, fault=None):
    s = {"e_f": np.zeros((1, 1)), "run": np.zeros((1, 1)), "e_max": np.full((1, 1), 1e3), "sigma": np.zeros((1, 1))}
    p = {"a_f": 0.0, "e1": e1, "e2": e2, "lock": -1, "e_scale": 1e-5}
    sig = []
    for k, e in enumerate(es):
        f = 0.0 if fault is None else fault[k]
        s = supervisor_step(s, np.array([[e]]), float(we[k]), f, p, NUMPY)
        sig.append(s["sigma"][0, 0])
    return np.array(sig), s


def test_supervisor_hysteresis_and_window_ends():
    m = 10                                      # steps per window
    # window maxima: 5e-5 (H), 1e-5 (-> MRAC), 3e-5 (inside band: keep MRAC), 4e-5 (-> H), 3e-5 (keep H), 1.9e-5 (-> MRAC)
    maxima = [5e-5, 1e-5, 3e-5, 4e-5, 3e-5, 1.9e-5]
    es, we = [], []
    for mx in maxima:
        w = [0.1 * mx] * m
        w[3] = -mx                              # |e| counts, position inside the window irrelevant
        es += w
        we += [0] * (m - 1) + [1]
    sig, _ = _sup(es, we)
    per_window_after = sig[m - 1::m]
    np.testing.assert_array_equal(per_window_after, [0, 1, 1, 0, 0, 1])
    # switching only at window ends: sigma constant inside every window
    for k in range(len(maxima)):
        assert len(set(sig[k * m:(k + 1) * m - 1])) == 1


def test_supervisor_fault_forces_hinf_and_poisons_window():
    m = 10
    es = [1e-6] * (4 * m)
    we = ([0] * (m - 1) + [1]) * 4
    fault = [0.0] * (4 * m)
    fault[m + 2] = 1.0                          # a fault in window 2
    sig, _ = _sup(es, we, fault=fault)
    assert sig[m - 1] == 1                      # MRAC after the first clean window
    assert sig[m + 2] == 0                      # immediately back to H-inf
    assert sig[2 * m - 1] == 0                  # the faulty window does not count
    assert sig[3 * m - 1] == 1                  # next clean window -> MRAC


@pytest.mark.slow   # two 20 s compiled runs (~1 min on a fresh cache)
def test_abort_predicted_ends_an_mrac_that_a_small_jump_made_worse_than_hinf(K):
    """MRAC engaged and paying on a 5 Hz sine (a 140 Hz servo valve as truth plant); at 4.74 s the
    plant jumps to (1.4 a1, 1.19 a2, 0.91 b). The identification error peaks just below e2 (no
    detected jump) and H-inf alone isolates better on the new plant than before, so the record held
    at the engagement is stale. H-inf alone's run on the same scenario is the reference: before the
    jump the engagement pays, after it the loop must be back on H-inf, and from then on isolate as
    H-inf alone does (on the independent scenario this is built from, MRAC ran on and cost 1.097 x
    H-inf alone over the run)."""
    d = load(TUNED_BEFORE)
    assert d.supervisor.abort_predicted
    nom = np.array(d.plant.theta)
    tr = TruthSpec(components=(TruthComponent(kind="valve", bandwidth_hz=139.55, damping=0.7),), name="valve")
    sc = Scenario(duration_s=20.0, step_s=5e-4, environment=d.extra.get("environment"), truth=tr,
                  metric_window_s=(2.0, 20.0), theta0=tuple(nom * np.array([0.76, 0.93, 1.09])), noise_seed=1,
                  disturbance=DisturbanceSpec(kind="sine", frequency_hz=(5.0,), amplitude_m_s2=(1.0,)),
                  jumps=(JumpSpec(4.74, *(nom * np.array([1.4, 1.19, 0.91]))),))
    h, a = (simulate_batch(d, [sc], controller=K, mode=m, backend="auto")[0] for m in ("hinf", "hybrid"))

    def rms(r, lo, hi):
        m = (r.t >= lo) & (r.t < hi)
        return float(np.sqrt(np.mean(r.xdd[m] ** 2) / np.mean(r.zdd[m] ** 2)))

    assert h.ok and a.ok
    on = a.series["sigma"][(a.t >= 3.0) & (a.t < 4.74)]
    assert np.all(on == 1.0) and rms(a, 3.0, 4.7) < 0.95 * rms(h, 3.0, 4.7)   # engaged before the jump, paying
    sw = [t for t in a.metrics["switch_times_s"] if t > 4.74]
    assert sw and sw[0] < 4.74 + 3.0 and a.series["sigma"][-1] == 0.0      # back on H-inf, and stays there
    # the last 10 s on H-inf: the same controller on the same plant, up to the hand-over's decay (2 %)
    assert rms(a, 10.0, 20.0) <= 1.02 * rms(h, 10.0, 20.0)


def test_gate_is_the_where_form_on_indicators():
    """The gate written as "refuse the rise of sigma" is, on 0/1 indicators, exactly the rule it
    states: staying on MRAC or leaving it passes untouched, an engagement passes only when
    confident (the window before below e1) and predicted to pay. Every combination checked."""
    for sigma in (0.0, 1.0):
        for sigma_next in (0.0, 1.0):
            for e_prev, pred in ((1e-5, 0.3), (3e-5, 0.3), (1e-5, 0.65), (3e-5, 0.65)):
                ok = e_prev < E1 and pred ** 2 < 0.81 * 0.5
                want = sigma_next if sigma == 1.0 else sigma_next * float(ok)
                got = _step(sigma=sigma, sigma_next=sigma_next, rho_h=0.5, pred=pred, e_max_prev=e_prev, lock=0.0,
                            params=dict(P, guard=False))[2]
                assert got == want, (sigma, sigma_next, e_prev, pred)


def test_smooth_gate_keeps_a_held_sigma_and_blocks_a_partial_refused_engagement():
    """Smooth counterparts (the relaxed tuning model): a sigma held at 1 - 1e-3 under MRAC comes out
    of the gate unchanged (a product with the active sigma would square it every step and end the
    engagement within ~10 steps), and a partial engagement of 0.02 (the Gaussian window-end
    pulse's neighbour step) that the gate refuses comes out as 0 (the where form passed
    0.02 x 0.98, which the monitor latched as a failed engagement). Tolerances: the held sigma is
    an identity of the formula (1e-12); the refused rise leaves 0.02 (1 - sigmoid(1e3 x 0.02)) =
    4e-11 of the smooth max(x, 0) (1e-9)."""
    ca = pytest.importorskip("casadi")

    ops = CasadiOps(1.0e3)
    th = np.ones((3, 1))

    def run(sigma, sigma_next, e_max_prev, pred):
        s = {"sigma": sigma, "e_max": e_max_prev, "g_h": 0.0, "g_on": 0.0, "g_lock": 0.0, "g_m": pred ** 2,
             "g_x2": 0.5, "g_z2": 1.0, "g_t": 10.0, "g_sr": 0.0, "g_sw": 0.0, "g_th": ca.DM(th), "g_cv": 1.0,
             "g_q": 0.5, "g_cx": 0.0, "g_cz": 0.0, "g_wx": 0.0, "g_wz": 0.0, "g_wq": 1e3}
        pm = {"pm_x": 0.5, "pm_z": 1.0, "pm_lock": 0.0, "pm_q": 0.5, "pm_t": 0.1}
        s = {k: ca.DM(v) for k, v in s.items()}
        pm = {k: ca.DM(v) for k, v in pm.items()}
        one = ca.DM(1.0)
        _, _, sig = guard_step(s, pm, ca.DM(sigma_next), ca.DM(1e-5), ca.DM(1e-5), ca.DM(0.0), one, one, one,
                               ca.DM(pred), ca.DM(0.0), ca.DM(0.0), ca.DM(th), one, ca.DM(0.0),
                               dict(P, guard=False, e_scale=5e-4), ops)
        return float(sig)

    assert run(1 - 1e-3, 1 - 1e-3, 3e-5, 0.65) == pytest.approx(1 - 1e-3, abs=1e-12)     # held, gate "no"
    assert run(0.0, 0.02, 3e-5, 0.65) == pytest.approx(0.0, abs=1e-9)                    # refused rise
    assert run(0.0, 0.02, 1e-5, 0.3) == pytest.approx(0.02, rel=1e-6)                     # a passed rise


def test_smooth_monitor_reads_a_held_sigma_as_no_failed_engagement():
    """performance_step's "an engagement the error supervisor ends within perf_settle_s failed" is
    the fall of sigma: with sigma held at 1 - 1e-3 (smooth set) no lockout is set (the product
    on (1 - sigma_next) set 1e-3 per step, which fed back through the lockout and doubled per step);
    a real fall 1 -> 0 within the settle time still locks out (exact value 1 in the smooth set up
    to the sigmoid of the settle comparison, ~1 - 1e-100 here)."""
    ca = pytest.importorskip("casadi")

    ops = CasadiOps(1.0e3)
    p = dict(pm_a=0.99, pm_margin2=1.21, pm_settle=0.25, h=5e-4)

    def lock(sigma, sigma_next):
        s = {k: ca.DM(v) for k, v in dict(pm_x=0.5, pm_z=1.0, pm_q=0.5, pm_t=0.01, pm_lock=0.0, sigma=sigma).items()}
        rows, _ = performance_step(s, ca.DM(0.7), ca.DM(1.0), ca.DM(sigma_next), ca.DM(0.0), p, ops)
        return float(rows["pm_lock"])

    assert lock(1 - 1e-3, 1 - 1e-3) == pytest.approx(0.0, abs=1e-12)
    assert lock(1.0, 0.0) == pytest.approx(1.0, abs=1e-9)


# The options of the recommended design beyond the gate and the monitor (abort_predicted, guard_reset,
# relock_move) in the smooth operation set of the relaxed tuning model (workbench/tune/relaxed.py):
# their smooth counterparts tend to the 0/1 rules as the sharpness grows, and do not leak a held
# state. The cases are the exact rules' own (above); every comparison in them has a margin of at
# least 0.01 in its units (mean-square ratios, relative estimate moves, seconds against k = 1e4:
# sigmoid(-100) ~ 4e-44), so the smooth result is the exact one up to the smooth |x| and max
# (1/k and log 2 / k = 7e-5 on the estimate's move, far inside the 0.01 margins): 1e-6 on 0/1 results.
SHARP = 1.0e4
ABORT_ON = dict(sigma=1.0, sigma_next=1.0, lock=0.0, g_q=0.5, pm_t=1.5, c_x=0.2 * 1001 - 1, c_z=1000.0,
                params=dict(P, abort2=1.02 ** 2))
RELOCK = dict(rho_h=0.5, lock=1.0, params=dict(P, relock=0.05))


@pytest.mark.parametrize("case", [
    dict(ABORT_ON, live=(0.2, 0.4, 0.27, 1.0)),            # abort_predicted ends the engagement
    dict(ABORT_ON, live=(0.2, 0.4, 0.25, 1.0)),            # ... not below the scaled record
    dict(ABORT_ON, live=(0.4, 0.4, 0.27, 1.0)),            # ... nor with the prediction unchanged
    dict(ABORT_ON, live=(UNSTABLE_M2, 0.4, 0.27, 1.0)),    # no prediction: never aborts
    dict(RELOCK, extra={"pm_lock": 1.0, "g_lt": [1.0, 1.0, 0.94]}),              # relock lifts
    dict(RELOCK, extra={"pm_lock": 1.0, "g_lt": [1.0, 1.0, 0.96]}),              # ... not after 4 %
    dict(RELOCK, g_cv=0.0, extra={"pm_lock": 1.0, "g_lt": [1.0, 1.0, 0.94]}),    # ... nor unsettled
    dict(RELOCK, extra={"pm_lock": 0.0, "g_lt": [0.0, 0.0, 0.0]}),               # the rise holds th
    dict(),                                                # the guard fires
])
def test_smooth_guard_step_tends_to_the_exact_rules_of_the_newer_options(case):
    pytest.importorskip("casadi")
    rows, lock, sig = _step(**case)
    rows_s, lock_s, sig_s = _step(**case, ops=CasadiOps(SHARP))
    assert sig_s == pytest.approx(sig, abs=1e-6) and lock_s == pytest.approx(lock, abs=1e-6)
    for k in ("g_on", "g_lock", "g_cv") + (("g_lt",) if "g_lt" in rows else ()):
        assert np.allclose(rows_s[k], rows[k], rtol=0, atol=1e-6), k


def test_smooth_relock_holds_the_estimate_of_a_held_lockout():
    """relock_move's "the estimate held when the lockout was set" follows the RISE of the lockout in
    force (lt(0.5, lock), as the lockout acts): a lockout held at 1 - 1e-3 (or a partial 0.5) leaves
    the held estimate where it was, exactly (the rise is 0, and 0 x sigmoid(0) = 0), so the 5 % move
    is measured from the estimate the lockout was set with; the product lock (1 - lock_before) moved
    it 1e-3 (0.25) of the way to the current estimate on every step, and the relaxed lockout never
    lifted. A partial lock of 0.38 (a soft abort on the step it fired; measured on a 4-s run of the
    recommended design at k = 3e4) is not in force: the held estimate is not blended with its
    initial 0 (the blend put the estimate 60 % "away" from it and the lift cleared the lock at once)
    and the lock is not lifted (sigmoid(-0.12 x 3e3) ~ 1e-157 of either)."""
    pytest.importorskip("casadi")
    ops = CasadiOps(3.0e3)
    for held in (1.0 - 1e-3, 0.5):
        rows, _, _ = _step(**dict(RELOCK, lock=held, rho_h=0.5), ops=ops,
                           extra={"pm_lock": held, "g_lt": [1.0, 1.0, 0.97]})
        assert np.array_equal(rows["g_lt"], [1.0, 1.0, 0.97]), held
    rows, lock, _ = _step(**dict(RELOCK, lock=0.38, rho_h=0.5), ops=ops, extra={"pm_lock": 0.0, "g_lt": [0.0, 0.0, 0.0]})
    assert np.allclose(rows["g_lt"], 0.0, rtol=0, atol=1e-12) and lock == pytest.approx(0.38, abs=1e-12)


def test_smooth_abort_predicted_is_free_of_the_disturbance_scale():
    """abort_predicted compares products of mean squares (H-inf's record x its prediction x z''^2
    against MRAC's x''^2 x the prediction at the engagement), which move with the square of the
    disturbance's amplitude: its comparison is made on the relative difference, so the smooth
    decision at the polish's sharpness (3e3) is the same for a disturbance 100 x weaker (mean
    squares 1e-4 x: the plain lt(a, b) has the width 1/k = 3e-4 in absolute units there, wider than
    the 1e-5 difference of the two sides, and read 0.5). The exact rule is scale-free too. Tolerance:
    the sigmoid of the relative margin 0.019 x 3e3 = 56, 1e-20 from 0/1."""
    pytest.importorskip("casadi")
    ops = CasadiOps(3.0e3)
    for lx, want in ((0.27, 0.0), (0.25, 1.0)):
        for sc in (1.0, 1e-4):          # MRAC's and H-inf's mean squares since the engagement scaled
            live = (0.2, 0.4, lx * sc, 1.0 * sc)
            assert _step(**ABORT_ON, live=live)[2] == want
            assert _step(**ABORT_ON, live=live, ops=ops)[2] == pytest.approx(want, abs=1e-12), (lx, sc)


def test_smooth_degradation_onset_tends_to_the_exact_one_and_resets_once_per_stretch():
    """guard_reset in the smooth set: at k = 1e5 the onset and its latch are the exact ones on the
    exact rule's cases (the smallest margin is the latch's h / 2 = 2.5e-4 s: sigmoid(-25) = 1e-11;
    1e-6); and over a degraded
    stretch, stepped as the loop steps it (g_h growing by h, the latch carried), the onsets sum to
    one reset (within 1e-3: the smooth onset spreads over the few steps where lt(g_settle, g_h)
    rises, the latch (1 - g_rs) stops it) at the polish's k = 3e3."""
    ca = pytest.importorskip("casadi")

    def onset(ops, sigma=0.0, g_h=0.2, slow=4.0, g_t=10.0, g_rs=0.0):
        s = {"sigma": _r(sigma), "g_h": _r(g_h), "g_x2": _r(slow), "g_z2": _r(1.0), "g_t": _r(g_t), "g_rs": _r(g_rs)}
        if ops is not NUMPY:
            s = {k: ca.DM(v) for k, v in s.items()}
        o, rs = degradation_onset(s, P, ops)
        return float(o[0, 0]), float(rs[0, 0])

    for kw in (dict(), dict(g_rs=1.0), dict(g_h=0.0, g_rs=1.0), dict(g_h=0.05), dict(slow=0.9),
               dict(g_t=0.5 * GUARD_TIME_S), dict(sigma=1.0)):
        assert onset(CasadiOps(1.0e5), **kw) == pytest.approx(onset(NUMPY, **kw), abs=1e-6), kw
    ops, g_rs, total = CasadiOps(3.0e3), 0.0, 0.0
    for i in range(1, 800):                                 # 0.4 s of degradation, guard_settle_s 0.1
        o, g_rs = onset(ops, g_h=i * P["h"], g_rs=g_rs)
        total += o
    assert total == pytest.approx(1.0, abs=1e-3) and g_rs == pytest.approx(1.0, abs=1e-6)
def _delay_case(d, jump, duration_s):
    """The guard's case: the 0.78 ms delay truth plant (Padé 3), a 20 Hz sine of 1 m/s^2 and a jump
    at 3 s to ``jump`` x the design's nominal (a1, a2, b); the metric from 2 s."""
    nom = np.array(d.plant.theta)
    tr = TruthSpec(components=(TruthComponent(kind="delay", delay_s=0.78e-3, pade_order=3),), name="delay")
    return Scenario(duration_s=duration_s, step_s=5e-4, environment=d.extra.get("environment"), truth=tr,
                    metric_window_s=(2.0, duration_s),
                    disturbance=DisturbanceSpec(kind="sine", frequency_hz=(20.0,), amplitude_m_s2=(1.0,)),
                    jumps=(JumpSpec(3.0, *(nom * np.array(jump))),))


def _late(r, t0):
    m = r.t >= t0
    return float(np.sqrt(np.mean(r.xdd[m] ** 2) / np.mean(r.zdd[m] ** 2)))


def _window(r, lo, hi):
    m = (r.t >= lo) & (r.t < hi)
    return float(np.sqrt(np.mean(r.xdd[m] ** 2) / np.mean(r.zdd[m] ** 2)))


@pytest.mark.slow   # three compiled 8 s runs (~1 min on a fresh cache)
def test_abort_since_jump_keeps_an_mrac_that_beats_hinf_on_the_jumped_plant(K):
    """An 8-25 Hz band, estimates 22 % off, a jump at 6.59 s to (291, 76842, 5396): H-inf isolated
    well before it (mean-square ratio ~0.04) and about 1 after it; MRAC engages 0.7 s after the jump
    and beats H-inf alone. The abort's record of H-inf is its slow ratio (2 s) held at the engagement,
    still the pre-jump plant's (0.36 in mean square): without abort_since_jump the paying MRAC is
    aborted 1 s later and the hand-over's transient costs more than the engagement gained; with it,
    H-inf's ratio since the jump is the record and MRAC stays. Reference: H-inf alone on the same run."""
    d = load(TUNED_BEFORE)
    d = replace(d, supervisor=replace(d.supervisor, abort_since_jump=False))
    on = replace(d, supervisor=replace(d.supervisor, abort_since_jump=True))
    sc = Scenario(duration_s=9.5, step_s=5e-4, environment=d.extra.get("environment"), noise_seed=808199744,
                  theta0=(360.97, 111690.7, 6020.6), metric_window_s=(2.0, 9.5),
                  disturbance=DisturbanceSpec(kind="random", band_hz=(8.0, 25.0), rms_m_s2=1.331, seed=1181427001),
                  jumps=(JumpSpec(6.587, 290.97, 76842.2, 5396.4),))
    h = simulate_batch(d, [sc], controller=K, mode="hinf", backend="auto")[0]
    a = simulate_batch(d, [sc], controller=K, mode="hybrid", backend="auto")[0]
    b = simulate_batch(on, [sc], controller=K, mode="hybrid", backend="auto")[0]
    assert h.ok and a.ok and b.ok
    assert _window(h, 2.0, 6.5) < 0.3 and _window(h, 7.0, 9.5) > 0.8       # H-inf degraded by the jump
    eng = [t for t in b.metrics["switch_times_s"] if 6.6 < t < 8.0]
    assert eng and b.series["sigma"][-1] == 1.0                             # engaged after the jump, kept
    assert any(8.0 < t < 9.0 for t in a.metrics["switch_times_s"])          # without the option: aborted
    # after the jump: with the option better than H-inf alone, without it worse (the abort's transient)
    assert _window(b, 6.6, 9.5) < 0.95 * _window(h, 6.6, 9.5)
    assert _window(a, 6.6, 9.5) > _window(b, 6.6, 9.5)

    def energy(r, t0):       # x'' energy over the 0.5 s after a switch (the benchmark's transient measure)
        m = (r.t >= t0) & (r.t < t0 + 0.5)
        return float(np.sum(r.xdd[m] ** 2))

    # the engagement's transient is bounded by H-inf alone's x'' over the same 0.5 s (measured 0.53 x);
    # the abort's hand-over without the option is the transient that cost the run (measured 2.5 x)
    assert energy(b, eng[0]) < energy(h, eng[0])
    abort = [t for t in a.metrics["switch_times_s"] if 8.0 < t < 9.0][0]
    assert energy(a, abort) > 1.5 * energy(h, abort)


@pytest.mark.slow   # three compiled 15 s runs with a truth plant (~1 min on a fresh cache)
def test_where_hinf_alone_saturates_guard_data_s_lets_the_guard_switch_and_the_hybrid_isolates(K):
    """The delay truth plant (0.78 ms, Pade 3), a 20 Hz sine and a jump at 3 s to (0.6 a1, 0.6 a2,
    1.4 b): H-inf alone grows into a saturated oscillation (the amplifier at its limit ~half the
    time, RMS ratio ~100) that never stops. The guard's convergence test refuses every window that
    saturated, so without guard_data_s nothing engages; with it the estimate settled on the
    unsaturated half of each period is accepted, MRAC engages and, after the engagement, the hybrid
    isolates (ratio < 1 from 6 s) with the stroke inside the 50 mm limit."""
    d = load(TUNED_BEFORE)
    d = replace(d, supervisor=replace(d.supervisor, guard_data_s=0.0))
    on = replace(d, supervisor=replace(d.supervisor, guard_data_s=0.5))
    sc = _delay_case(d, [0.6, 0.6, 1.4], 15.0)
    h = simulate_batch(d, [sc], controller=K, mode="hinf", backend="auto")[0]
    n = simulate_batch(d, [sc], controller=K, mode="hybrid", backend="auto")[0]
    g = simulate_batch(on, [sc], controller=K, mode="hybrid", backend="auto")[0]
    assert h.ok and _late(h, 6.0) > 50.0 and h.metrics["saturation_time_s"] > 3.0
    assert not n.metrics["switch_times_s"]                    # without the option: H-inf throughout
    assert g.ok and g.metrics["switch_times_s"] and 3.0 < g.metrics["switch_times_s"][0] < 6.0
    assert _late(g, 6.0) < 1.0
    assert g.metrics["stroke_m"] < 0.05


@pytest.mark.slow   # a 4 s numpy run with a truth plant (~10 s, ~30 s on a loaded machine) and its compiled twin
def test_compiled_runs_abort_since_jump_and_guard_data_s_like_numpy(K):
    """The compiled library is generated from the same loop_step, so the rows of abort_since_jump
    (H-inf's sums since a detected jump) and guard_data_s (the estimator's data in a degraded
    stretch) must come out of it as out of numpy: the delay truth plant's saturated oscillation,
    4 s, with its detected jump at ~3.1 s and the guard's engagement at ~3.8 s (which needs g_nd: the
    windows before it saturated). Same switch times; every recorded signal and the final state of the
    new rows within 1e-9 relative (the 1e-12 of the named scenarios, with room for the growth of
    rounding through ~0.7 s of saturated oscillation; measured 2.6e-13)."""
    d = load("designs/zhang2005_tuned.toml")
    assert d.supervisor.abort_since_jump and d.supervisor.guard_data_s > 0
    _assert_compiled_matches_numpy(d, K, [0.6, 0.6, 1.4], ("g_jx", "g_jz", "g_jt", "g_nd"))


def _assert_compiled_matches_numpy(d, K, jump, rows):
    """The delay case with a jump at 3 s to ``jump`` x nominal, 4 s, numpy and compiled: the same switch
    times (one engagement in (3, 4) s), the state ``rows`` and every recorded signal within 1e-9 relative.
    Returns the numpy run."""
    sc = _delay_case(d, jump, 4.0)
    a = engine.run_batch(d, [sc], K, backend="numpy")
    b = engine.run_batch(d, [sc], K, backend="compiled")
    assert a.switch_times_s == b.switch_times_s and a.switch_times_s[0] and 3.0 < a.switch_times_s[0][0] < 4.0
    for k in rows:
        assert k in a.final_state
        ref = a.final_state[k]
        assert np.max(np.abs(b.final_state[k] - ref)) <= 1e-9 * (np.max(np.abs(ref)) or 1.0), k
    for k in a.outputs:
        ref = a.outputs[k]
        scale = np.nanmax(np.abs(ref)) or 1.0
        assert np.nanmax(np.abs(b.outputs[k] - ref)) <= 1e-9 * scale, k
    return a


@pytest.mark.slow   # a compiled 15 s run with a delay truth plant and its H-inf twin (~20 s)
def test_guard_data_s_engagement_out_of_a_saturated_oscillation_does_not_run_past_the_stroke(K):
    """The tuning job's held-out scenario validate-0421-out (default job, seed 0, split validate,
    index 421: delay truth plant, band noise, a jump at 7.59 s outside the plant box, b 1.8 x
    nominal): H-inf alone grows into a saturated oscillation. guard_data_s used to engage MRAC at
    9.61 s at a step where the latent r_M swung at ~1 m/s; the double-pole conditioning carried
    that rate, r_in ran to 38 mm and x_r past the 50 mm stroke limit (diverged at 9.69 s). The
    hand-over test now waits for a calm r_M: the run must not diverge, stay well inside the stroke
    (30 mm: H-inf alone uses 13.6, the limit is 50), and isolate no worse than H-inf alone."""
    d = load("designs/zhang2005_tuned.toml")
    assert d.supervisor.guard_data_s > 0
    rec = load("designs/zhang2005_recommended.toml")
    sc = Scenario.from_spec(tune_scenarios.generate(rec.tuning, rec.plant, 0, "validate", 421),
                            rec.extra.get("environment"))
    assert sc.name == "validate-0421-out" and sc.truth is not None
    h = simulate_batch(d, [sc], controller=K, mode="hinf", backend="auto")[0]
    g = simulate_batch(d, [sc], controller=K, mode="hybrid", backend="auto")[0]
    assert h.ok and h.metrics["saturation_time_s"] > 1.0
    assert g.status == "ok", g.reason
    assert any(8.0 < t < 11.0 for t in g.metrics["switch_times_s"])       # the guard still engages
    assert g.metrics["stroke_m"] < 0.03
    assert g.metrics["rms_ratio"] <= h.metrics["rms_ratio"]


# abort_since_jump and guard_data_s (with its hand-over test) in the smooth set, on the exact rules'
# cases above: every comparison has a margin of at least 0.02 in its units (H-inf's fast ratio 0.98
# against guard_ratio^2 = 1; seconds: t_j 0.5 / 2.5 against GUARD_TIME_S, g_nd 0.3 / 0.6 against 0.5;
# the reach / g_hand 0.3 and 3.7 against 1), so at k = 1e4 the smooth result is the exact one up to
# the smooth min (log 2 / k where the two are close; here 0.03 apart): 1e-6 on the records and 0/1
# results. The operation set is the relaxed model's (RelaxedOps: |x| exact): the simulator's smooth
# |x|, sqrt(x^2 + 1/k^2), puts 1e-4 m into r_M's rate term, which the hand-over bound multiplies by
# 1/(e lambda h) = 74, and a calm hand-over (reach 3 mm) read 10.4 mm, past g_hand.
AJ = dict(rho_h=0.98, rho_slow=0.36, params=dict(P, abort_jump=True))
GD = dict(g_sw=1.0, params=dict(P, g_data=0.5, g_hand=0.01, g_lamh=10.0 * P["h"], g_dpole=True))


@pytest.mark.parametrize("case", [
    dict(AJ, extra={"g_jx": 0.9, "g_jz": 1.0, "g_jt": 0.5}),                  # the record since the jump
    dict(AJ, extra={"g_jx": 0.9, "g_jz": 1.0, "g_jt": GUARD_TIME_S + 0.5}),   # ... the slow one after it
    dict(AJ, jump=1.0, extra={"g_jx": 0.9, "g_jz": 1.0, "g_jt": 3.0}),        # a jump restarts the sums
    dict(AJ, sigma=1.0, sigma_next=1.0, g_q=0.5, extra={"g_jx": 0.9, "g_jz": 1.0, "g_jt": 0.5}),   # held
    dict(GD, extra={"g_nd": 0.6, "rM": 3e-3, "rM_now": 3e-3}),                # enough data, calm: engages
    dict(GD, extra={"g_nd": 0.3, "rM": 3e-3, "rM_now": 3e-3}),                # too little data
    dict(GD, g_cv=0.0, extra={"g_nd": 0.6, "rM": 3e-3, "rM_now": 3e-3}),      # unsettled estimate
    dict(GD, extra={"g_nd": 0.6, "rM": 2.5e-3, "rM_now": 3e-3}),              # a restless hand-over
])
def test_smooth_guard_step_tends_to_the_exact_rules_of_abort_since_jump_and_guard_data_s(case):
    pytest.importorskip("casadi")
    rows, lock, sig = _step(**case)
    rows_s, lock_s, sig_s = _step(**case, ops=RelaxedOps(SHARP))
    assert sig_s == pytest.approx(sig, abs=1e-6) and lock_s == pytest.approx(lock, abs=1e-6)
    # (g_q, H-inf's record, on abort_since_jump's cases only: in guard_data_s's the fast and slow
    # ratios tie at 4, where the smooth min is log 2 / k below them)
    aj = case["params"].get("abort_jump", False)
    for k in (("g_q",) if aj else ()) + ("g_on", "g_lock", "g_h") + tuple(
            k for k in ("g_jx", "g_jz", "g_jt", "g_nd") if k in rows):
        assert rows_s[k] == pytest.approx(rows[k], rel=1e-6, abs=1e-9), k


def test_smooth_degraded_stretch_counts_on_under_a_blended_sigma():
    """The time H-inf has been degraded (g_h) and guard_data_s's estimator data (g_nd) go on while
    H-inf is active AND degraded: in the smooth set at the polish's k = 3e3 a blended sigma of 0.02
    (a near-tie engagement the relaxed loop keeps 2 % of; measured 0.017 on a 4-s run of the
    recommended design) is H-inf active, and both grow by h per step as at sigma = 0 (exactly:
    lt(0.5, 0.98) = sigmoid(1440) = 1). The where form kept 0.98 of them per step: g_h and g_nd
    settled at 0.98 h / 0.02 = 25 ms and the guard's 0.5 s never came."""
    pytest.importorskip("casadi")
    ops = RelaxedOps(3.0e3)
    gd = dict(P, g_data=0.5, g_hand=0.01, g_lamh=10.0 * P["h"], g_dpole=True)
    rows, _, _ = _step(sigma=0.02, g_h=0.2, params=gd, ops=ops, extra={"g_nd": 0.3, "rM": 0.0, "rM_now": 0.0})
    assert rows["g_h"] == pytest.approx(0.2 + P["h"], rel=1e-12)
    assert rows["g_nd"] == pytest.approx(0.3 + P["h"], rel=1e-12)
    assert float(estimator_data(ops.ca.DM(0.3), ops.ca.DM(0.98), ops.ca.DM(0.0), P["h"], ops)) == \
        pytest.approx(0.3 + P["h"], rel=1e-12)
    # and a stretch that ends (bad_h 0) still resets both, in the smooth set too
    rows, _, _ = _step(sigma=0.0, rho_h=0.5, g_h=0.2, params=gd, ops=ops, extra={"g_nd": 0.3, "rM": 0.0, "rM_now": 0.0})
    assert rows["g_h"] == pytest.approx(0.0, abs=1e-12) and rows["g_nd"] == pytest.approx(0.0, abs=1e-12)


# guard_graded: the settle time graded by H-inf's measured degradation. With P's guard_settle_s = 0.1 and
# guard_ratio^2 = 1 the graded settle time is 0.1 / rho_H, at least 0.02 (a fifth); the plain rule needs
# 0.1 s below SEVERE^2 = 16. Every case has a margin of at least 0.005 s in g_h (and 0.02 in g_h rho_H
# against 0.1), so at k = 1e4 the smooth step is the exact one up to sigmoid(-50): 1e-6 on 0/1 results.
GRADED = [(dict(rho_h=4.0, g_h=0.035), 1.0),    # 0.14 > 0.1 (needs 0.025 s): fires
          (dict(rho_h=2.0, g_h=0.04), 0.0),     # 0.08 < 0.1 (needs 0.05 s): not yet
          (dict(rho_h=2.0, g_h=0.06), 1.0),     # 0.12 > 0.1: fires
          (dict(rho_h=15.0, g_h=0.015), 0.0),   # 0.225 > 0.1 but below the fifth (0.02 s): not yet
          (dict(rho_h=15.0, g_h=0.03), 1.0)]    # past the fifth: fires


@pytest.mark.parametrize("case,want", GRADED)
def test_guard_graded_settles_in_inverse_proportion_to_the_measured_degradation(case, want):
    graded = dict(P, g_graded=True)
    assert _step(**case, params=graded)[2] == want
    assert _step(**case)[2] == 0.0                      # the plain rule: guard_settle_s, or SEVERE's fifth
    # it grades the time only: the other tests of the guard still refuse
    for refuse in (dict(rho_slow=1.0), dict(sat=1.0), dict(moved=0.05), dict(rob=0.0), dict(pred=5.0)):
        assert _step(**dict(case, **refuse), params=graded)[2] == 0.0, refuse


@pytest.mark.parametrize("case,want", GRADED)
def test_smooth_guard_graded_tends_to_the_exact_rule(case, want):
    pytest.importorskip("casadi")
    graded = dict(P, g_graded=True)
    assert _step(**case, params=graded, ops=RelaxedOps(SHARP))[2] == pytest.approx(want, abs=1e-6)


def test_guard_graded_onset_of_guard_reset_on_the_graded_settle_time():
    """guard_reset with guard_graded: the covariance reset comes on the graded settle time (the monitor's
    fast ratio pm_x / pm_z; guard_settle_s 0.1, guard_ratio^2 1), the slow ratio's test unchanged."""
    graded = dict(P, g_graded=True)

    def onset(p, g_h, fast, slow=4.0):
        s = {"sigma": _r(0.0), "g_h": _r(g_h), "g_x2": _r(slow), "g_z2": _r(1.0), "g_t": _r(10.0), "g_rs": _r(0.0),
             "pm_x": _r(fast), "pm_z": _r(1.0)}
        return float(degradation_onset(s, p, NUMPY)[0][0, 0])

    assert onset(graded, 0.035, 4.0) == 1.0 and onset(P, 0.035, 4.0) == 0.0
    assert onset(graded, 0.04, 2.0) == 0.0 and onset(graded, 0.06, 2.0) == 1.0
    assert onset(graded, 0.015, 15.0) == 0.0                # the fifth is the floor
    assert onset(graded, 0.035, 4.0, slow=0.9) == 0.0       # the slow ratio isolates


def test_guard_graded_needs_the_guard():
    raw = load("designs/zhang2005_recommended.toml").raw
    bad = dict(raw, supervisor=dict(raw["supervisor"], hinf_guard=False, guard_reset=False, guard_data_s=0.0,
                                    guard_graded=True))
    with pytest.raises(DesignError, match="supervisor.guard_graded.*hinf_guard"):
        from_dict(bad)
    with pytest.raises(DesignError, match="supervisor.guard_graded"):
        from_dict(dict(raw, supervisor=dict(raw["supervisor"], guard_graded=1.5)))
    assert not load("designs/zhang2005_tuned.toml").supervisor.guard_graded


# guard_relock: the guard's lock (a guard engagement ended) lifted like relock_move lifts the monitor's
# lockout. H-inf active and degraded (the guard's other tests pass), the guard locked, the estimate
# held at the lock g_gt; P's guard_converged is 0.02, relock_move 0.05 here. Margins of 0.01 in the
# relative move (0.06 / 0.04 against 0.05) and 0.03 in the settle test (0.05 against 0.02): at k = 1e4
# the smooth step is the exact one up to sigmoid(-100) and the smooth |x| (1/k): 1e-6 on 0/1 results.
# (relock_move's own rows: the monitor's lockout in force since before, its estimate the current one)
GRL = dict(g_lock=1.0, params=dict(P, g_relock=True, relock=0.05))
_RL = {"pm_lock": 1.0, "g_lt": [1.0, 1.0, 1.0]}
RELOCK_GUARD = [(dict(GRL, extra=dict(_RL, g_gt=[1.0, 1.0, 0.94])), 1.0),            # moved 6 %, settled: fires
                (dict(GRL, extra=dict(_RL, g_gt=[1.0, 1.0, 0.96])), 0.0),            # moved 4 % only
                (dict(GRL, g_cv=0.0, extra=dict(_RL, g_gt=[1.0, 1.0, 0.94])), 0.0),  # not settled in the last window
                (dict(GRL, moved=0.05, extra=dict(_RL, g_gt=[1.0, 1.0, 0.94])), 0.0)]  # ... nor in this one


@pytest.mark.parametrize("case,want", RELOCK_GUARD)
def test_guard_relock_lifts_the_guard_s_lock_on_a_moved_settled_estimate(case, want):
    rows, _, sig = _step(**case)
    assert sig == want and rows["g_lock"] == 1.0 - want
    assert _step(**dict(case, params=dict(P, relock=0.05), extra=_RL))[2] == 0.0   # without it: locked


@pytest.mark.parametrize("case,want", RELOCK_GUARD)
def test_smooth_guard_relock_tends_to_the_exact_rule(case, want):
    pytest.importorskip("casadi")
    rows, _, sig = _step(**case, ops=RelaxedOps(SHARP))
    assert sig == pytest.approx(want, abs=1e-6) and rows["g_lock"] == pytest.approx(1.0 - want, abs=1e-6)


def test_guard_relock_holds_the_estimate_where_the_guard_s_lock_is_set():
    """A guard engagement that ends sets the lock; its estimate (th = 1, 1, 1 in _step) is the one held."""
    rows, _, sig = _step(sigma=1.0, sigma_next=0.0, g_on=1.0, lock=0.0, params=GRL["params"],
                         extra=dict(_RL, g_gt=[0.0, 0.0, 0.0]))
    assert sig == 0.0 and rows["g_lock"] == 1.0 and np.array_equal(rows["g_gt"], np.ones(3))


def test_guard_zeros_and_guard_relock_need_the_guard():
    raw = load("designs/zhang2005_recommended.toml").raw
    sup = raw["supervisor"]
    with pytest.raises(DesignError, match="supervisor.guard_zeros.*hinf_guard"):
        from_dict(dict(raw, supervisor=dict(sup, hinf_guard=False, guard_reset=False, guard_data_s=0.0,
                                            guard_zeros=[-1.6, -100.0])))
    with pytest.raises(DesignError, match=r"supervisor.guard_zeros\[1\].*negative"):
        from_dict(dict(raw, supervisor=dict(sup, guard_zeros=[-1.6, 100.0])))
    with pytest.raises(DesignError, match="supervisor.guard_zeros.*list"):
        from_dict(dict(raw, supervisor=dict(sup, guard_zeros=-1.6)))
    with pytest.raises(DesignError, match="supervisor.guard_zeros.*as many zeros as .mrac. G_m has .2."):
        from_dict(dict(raw, supervisor=dict(sup, guard_zeros=[-1.6])))          # checked at load, against G_m
    assert from_dict(dict(raw, supervisor=dict(sup, guard_zeros=[-1.6, -100.0]))).supervisor.guard_zeros == (-1.6, -100.0)
    with pytest.raises(DesignError, match="supervisor.guard_relock.*relock_move"):
        from_dict(dict(raw, supervisor=dict(sup, relock_move=0.0, guard_relock=True)))
    # the paper's exact scheme has neither; the shipped tuned design carries both (docs/supervisor_guard.md)
    paper = load("designs/zhang2005.toml").supervisor
    assert paper.guard_zeros == () and not paper.guard_relock
    tuned = load("designs/zhang2005_tuned.toml").supervisor
    assert tuned.guard_zeros == (-1.6, -100.0) and tuned.guard_relock


@pytest.mark.slow   # two compiled 8 s runs with a truth plant and two 15 s runs (~30 s on a fresh cache)
def test_guard_zeros_acts_on_engagements_out_of_a_degraded_hinf_only(K):
    """The delay truth plant with a jump at 3 s to (1.0, 0.6, 1.0) x nominal: H-inf alone amplifies (1.6)
    and MRAC engages at 3.55 s out of it. With guard_zeros = (-1.6, -100) that MRAC tracks G_m with the
    paper's zeros, whose ideal 20 Hz ratio is 0.83 (the design's own zeros: 0.95), and from 5 s the
    hybrid isolates clearly better (measured 0.861 against 0.983; asserted 0.05 apart); the fade-in is
    complete (g_phi within 1e-6 of 1 after 4.4 s of e^{-lambda t}) and the reference the MRAC tracks has
    no step at the switch (its largest sample-to-sample change within 0.2 s of the switch no larger than
    elsewhere under H-inf). Where H-inf is not degraded (held-out scenario validate-0000: a multisine,
    two jumps, four switches) the option changes nothing: the runs are the same to the bit."""
    d = load("designs/zhang2005_tuned.toml")
    assert d.supervisor.guard_zeros == (-1.6, -100.0)
    off = replace(d, supervisor=replace(d.supervisor, guard_zeros=()))
    sc = _delay_case(d, [1.0, 0.6, 1.0], 8.0)
    a = engine.run_batch(d, [sc], K, backend="auto")
    b = engine.run_batch(off, [sc], K, backend="auto")
    t = a.t
    sw = a.switch_times_s[0]
    assert sw == b.switch_times_s[0] and 3.0 < sw[0] < 4.0

    def late(res):
        m = t >= 5.0
        return float(np.sqrt(np.mean(res.outputs["xdd"][0, m] ** 2) / np.mean(res.outputs["zdd"][0, m] ** 2)))

    assert late(a) < late(b) - 0.05
    assert a.final_state["g_dz"][0, 0] == 1.0 and a.final_state["g_phi"][0, 0] == pytest.approx(1.0, abs=1e-6)
    k = int(round(sw[0] / (t[1] - t[0])))
    dr = np.abs(np.diff(a.outputs["r_in"][0]))
    assert dr[k - 400:k + 400].max() <= dr[k - 4000:k - 400].max()
    rec = load("designs/zhang2005_recommended.toml")
    sc0 = Scenario.from_spec(tune_scenarios.generate(rec.tuning, rec.plant, 0, "validate", 0), rec.extra.get("environment"))
    p = simulate_batch(d, [sc0], controller=K, mode="hybrid", backend="auto")[0]
    q = simulate_batch(off, [sc0], controller=K, mode="hybrid", backend="auto")[0]
    assert len(p.metrics["switch_times_s"]) >= 2 and np.array_equal(p.xdd, q.xdd)


@pytest.mark.slow   # two compiled 15 s runs and H-inf alone (~20 s on a fresh cache)
def test_guard_relock_lets_the_guard_return_after_a_jump_ended_its_engagement(K):
    """Held-out scenario validate-0126-out (a 28 Hz sine, jumps at 2.20 s and 7.64 s, out of the plant
    box): a guard engagement at 5.24 s ends at 7.80 s, after the second jump (seen before the lock is
    set, so it does not clear it); H-inf alone then amplifies ~23 x to the end. Without guard_relock
    the guard stays locked and the hybrid equals H-inf alone there (measured 0.98 x H-inf alone over
    the run); with it the lock is lifted on the moved, settled estimate, MRAC engages again and the
    hybrid is at 0.29 x H-inf alone (asserted below 0.5, and a third switch after 8 s)."""
    d = load("designs/zhang2005_tuned.toml")
    assert d.supervisor.guard_relock
    off = replace(d, supervisor=replace(d.supervisor, guard_relock=False))
    rec = load("designs/zhang2005_recommended.toml")
    sc = Scenario.from_spec(tune_scenarios.generate(rec.tuning, rec.plant, 0, "validate", 126), rec.extra.get("environment"))
    assert sc.name == "validate-0126-out"
    h = simulate_batch(d, [sc], controller=K, mode="hinf", backend="auto")[0]
    a = simulate_batch(d, [sc], controller=K, mode="hybrid", backend="auto")[0]
    b = simulate_batch(off, [sc], controller=K, mode="hybrid", backend="auto")[0]
    assert b.metrics["rms_ratio"] > 0.9 * h.metrics["rms_ratio"]
    assert a.metrics["rms_ratio"] < 0.5 * h.metrics["rms_ratio"]
    assert any(t > 8.0 for t in a.metrics["switch_times_s"]) and not any(t > 8.0 for t in b.metrics["switch_times_s"])


@pytest.mark.slow   # a 4 s numpy run with a truth plant (~20 s loaded) and its compiled twin
def test_compiled_runs_guard_zeros_like_numpy(K):
    """The prefilter's state, its fade-in and the degraded-engagement flag come out of the compiled
    library as out of numpy (the delay case of guard_zeros, 4 s, its engagement at 3.55 s): same
    switch times, the new rows and every recorded signal within 1e-9 relative (the bound of the
    other options' parity test above)."""
    d = load("designs/zhang2005_tuned.toml")
    a = _assert_compiled_matches_numpy(d, K, [1.0, 0.6, 1.0], ("g_f", "g_phi", "g_dz", "g_gt"))
    assert a.final_state["g_dz"][0, 0] == 1.0


def _ind027(d):
    """Scenario ind-027 of benchmarks/bench_hybrid_independent.py (N = 102, seed 2026), written out: a
    143 Hz valve truth plant, a 0.5-30 Hz band of 0.74 m/s^2 RMS, estimates 11-18 % off and jumps at 1.82 s
    and 8.38 s; 20 s, the metric from 2 s."""
    tr = TruthSpec(components=(TruthComponent(kind="valve", bandwidth_hz=143.05636697929398, damping=0.7),),
                   name="ind-27")
    return Scenario(duration_s=20.0, step_s=5e-4, environment=d.extra.get("environment"), truth=tr,
                    metric_window_s=(2.0, 20.0), noise_seed=665206873,
                    disturbance=DisturbanceSpec(kind="random", band_hz=(0.5, 30.0), rms_m_s2=0.7362906836924623,
                                                seed=1817133546),
                    theta0=(412.5563167260282, 97916.35543006596, 5319.256793211185),
                    jumps=(JumpSpec(1.8245872538960186, 391.5860006028809, 95358.91924183434, 6418.722120847958),
                           JumpSpec(8.381097964753405, 500.4877888604742, 86336.1916409979, 5757.242808780534)))


@pytest.mark.slow   # two compiled 20 s runs with a truth plant and H-inf alone (~20 s on a fresh cache)
def test_guard_graded_engages_sooner_where_hinf_amplifies_and_the_hybrid_isolates(K):
    """ind-027: H-inf alone amplifies (2.43 from 2 s) after the jump at 1.82 s, at a fast ratio of 1.7-1.9,
    so the graded settle time is 0.5 x 1.44 / 3.3 ~ 0.22 s instead of 0.5 s. Its covariance reset and
    the guard's engagement come sooner: with the shipped design and guard_graded MRAC engages at 2.72 s
    (without it at 2.93 s) and the hybrid isolates, 0.974 from 2 s (without it 1.003). Asserted: the
    first engagement at least 0.1 s sooner, the ratio at least 0.02 lower and below 1."""
    d = load("designs/zhang2005_tuned.toml")
    on = replace(d, supervisor=replace(d.supervisor, guard_graded=True))
    sc = _ind027(d)
    h = simulate_batch(d, [sc], controller=K, mode="hinf", backend="auto")[0]
    a = simulate_batch(on, [sc], controller=K, mode="hybrid", backend="auto")[0]
    b = simulate_batch(d, [sc], controller=K, mode="hybrid", backend="auto")[0]
    assert h.metrics["rms_ratio"] > 1.2
    assert a.metrics["switch_times_s"][0] < b.metrics["switch_times_s"][0] - 0.1
    assert a.metrics["rms_ratio"] < min(1.0, b.metrics["rms_ratio"] - 0.02)
