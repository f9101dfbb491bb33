"""The relaxed model on the recommended design as it ships: every supervisor option it switches on
(immediate fallback, performance monitor, engagement gate, engage_check, the guard with its
converged-estimate test, abort_margin, abort_predicted, guard_reset, relock_move, abort_since_jump,
guard_data_s with its hand-over test) traced with smooth operations (workbench.tune.relaxed); the
step-level smooth counterparts of the last five are in tests/sim/test_supervisor.py."""

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from workbench.sim.engine import run_batch
from workbench.tune.gradcheck import exact_gradient_check
from workbench.tune.polish import point_names
from workbench.tune.relaxed import RelaxedModel, exact_costs

from tests.tune.relaxed_case import relaxed_case

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def case():
    """One 4-s training scenario of the recommended design (draw 9 of job seed 0: a valve truth
    plant, a jump at 1-2 s; MRAC engages, is left and engages again: 3 switches), H-inf alone's
    rows for the paired cost, and the exact run's switching."""
    c = relaxed_case(ROOT / "designs" / "zhang2005_recommended.toml", 9, metric_from_s=0.5)
    D, sc, K = c["D"], c["sc"], c["K"]
    res = run_batch(D, sc, K, mode="hybrid", bumpless=True, backend="casadi", record=("sigma",))
    return dict(c, res=res, sigma=np.asarray(res.outputs["sigma"]).ravel())


def test_every_option_of_the_recommended_design_is_a_decision_variable(case):
    """The design runs the monitor, the gate, engage_check, the guard, abort_margin with
    abort_predicted and abort_since_jump, guard_reset, relock_move and guard_data_s; their
    thresholds are the model's variables (abort_predicted and abort_since_jump act on abort_margin's
    test, guard_reset on the guard's degradation test: no threshold of their own), and the
    engagement test is the exact run's."""
    sup = case["D"].supervisor
    assert sup.immediate_fallback and sup.performance_monitor and sup.engage_gate and sup.engage_check
    assert sup.hinf_guard and sup.abort_margin > 0 and sup.abort_predicted and sup.guard_reset
    assert sup.relock_move > 0 and sup.abort_since_jump and sup.guard_data_s > 0
    assert case["thr"] == ("perf_margin", "engage_margin", "guard_ratio", "guard_converged", "abort_margin",
                           "relock_move", "guard_data_s")
    assert case["m"].L.engage is not None
    assert case["m"].nz == 3 + 6 + 7


def test_the_exact_run_records_the_engagement_test_behind_each_chunk(case):
    """engage_check's ratio per chunk (what the relaxed model compares with engage_margin) gives
    the chunk's pay exactly: pay = worst < engage_margin, on every chunk."""
    sch = case["res"].schedule
    W = np.asarray(sch.engage_worst)
    pay = np.array([p["pay"][0, 0] for p in sch.params])
    assert W.shape == (len(sch.params), 1)
    assert np.array_equal(pay > 0.5, W[:, 0] < case["D"].supervisor.engage_margin)
    assert pay.any() and not pay.all()          # the test passed and failed in this run


def test_exact_operations_reproduce_the_simulator_with_every_option(case):
    """Traced with exact operations the model is the simulator: the same cost (1e-9 relative:
    the same floating-point program up to casadi's evaluation order) and the same switching, step
    for step."""
    c = case
    me = RelaxedModel(c["D"], c["sc"], c["K"], c["w"], exact=True, **c["kw"])
    ex = exact_costs(c["D"], c["sc"], c["K"], c["q"], c["w"], reference=c["ref"])[0]
    assert ex["n_switches"] == 3
    assert me.value(c["x"]) == pytest.approx(ex["cost"], rel=1e-9)
    sig = np.asarray(me.Y(me.to_z(c["x"]), me.sharpness()))[1]          # row 1 of Y_NAMES: sigma
    assert np.array_equal(sig, c["sigma"][:sig.size])


def test_the_relaxed_loop_switches_where_the_exact_one_does(case):
    """At k = 3e3 (the polish's sharpness) the relaxed sigma follows the exact switching: within
    0.5 of it on all but 1 % of the steps (the Gaussian window-end pulse smears a switch over
    +-1 step; measured: on every step), and the relaxed cost is the exact one within 1 % (measured
    0.15 %; 0.03 % on the job's first four 15-s scenarios). Before the gate's and the monitor's
    smooth counterparts refused only a rise / counted only a fall of sigma and the lockout acted
    through lt(0.5, lock), the relaxed loop engaged MRAC in part and let it decay (here: 12.5 % of
    the steps on the wrong controller at k = 1e3, the second engagement lost) or never engaged it
    (the job's scenarios: relaxed cost H-inf alone's, 1.005, where the exact one is 0.96)."""
    c = case
    m = c["m"]
    sig = np.asarray(m.Y(m.to_z(c["x"]), m.sharpness(3.0e3)))[1]
    assert c["sigma"].mean() > 0.2                                  # MRAC is on for a quarter of the run
    assert np.mean(np.abs(sig - c["sigma"][:sig.size]) > 0.5) < 0.01
    ex = exact_costs(c["D"], c["sc"], c["K"], c["q"], c["w"], reference=c["ref"])[0]["cost"]
    assert m.value(c["x"], 3.0e3) == pytest.approx(ex, rel=0.01)


@pytest.mark.slow
def test_relaxed_gradient_in_G_m_agrees_with_the_exact_simulator(case):
    """The relaxed gradient at k = 3e3 (the polish's) against central differences of the EXACT
    simulator in G_m's six pole parameters, where the exact cost has a derivative: at steps 0.02
    and 0.005 (log units) the exact runs at all four points switch at the same steps as at the
    centre (checked: the cost is smooth there) and the two differences agree within 2 % (measured
    0.03-1.2 %). At the steps 0.2 and 0.1 this test used before, every direction moved a switch time, and
    the differences mixed the staircase in (log_omega_1: -0.024 and -0.053 around a derivative of
    -0.030): that, not the relaxed gradient, is why it agreed on 2 of 4. The relaxed gradient has the
    exact derivative's sign on all six and is within a factor 4 of it (measured ratios 1.2-3.5: the
    relaxed loop's switching is blended over the window-end pulse's +-1 step, so it also carries the
    switch times' own move; the frozen exact-operation trace has one sign wrong, the RST re-solves
    held at the reference run's estimates)."""
    c = case
    r = exact_gradient_check(c["m"], c["x"], k=3.0e3, steps=(0.02, 0.005), smooth_rtol=0.02, agree_factor=4.0,
                             variables=range(3, 9), names=point_names(c["m"])[3:9])
    assert all(row["same_switching"] for row in r["rows"]), r["rows"]
    assert r["n_smooth"] == 6 and r["n_agree"] == 6, r["rows"]


@pytest.fixture(scope="module")
def abort_case():
    """Draw 3 of the same family: MRAC engages at 2.5 s and abort_predicted ends it at 3.5 s (the
    exact run switches twice; the same design without abort_predicted switches once)."""
    return relaxed_case(ROOT / "designs" / "zhang2005_recommended.toml", 3, metric_from_s=0.5)


@pytest.mark.slow
def test_abort_predicted_at_the_relaxations_limit(abort_case):
    """At k = 3e4 the relaxed loop switches where the exact one does, abort_predicted's fall-back
    included: sigma within 0.5 of the exact on all but 0.1 % of the steps (measured: 1 step of
    8000, the Gaussian window pulse's neighbour) and the cost within 0.5 % (measured 0.19 %).
    Without the option the exact run stays on MRAC (one switch), so the agreement is the
    option's. (At the polish's k = 3e3 the engagement at 2.5 s, a near-tie of the gate's
    comparisons, is blended to sigma = 0.017, and the relaxed cost is 0.8 % below the exact one.)"""
    c = abort_case
    D, m = c["D"], c["m"]
    res = run_batch(D, c["sc"], c["K"], mode="hybrid", bumpless=True, backend="casadi", record=("sigma",))
    sig_ex = np.asarray(res.outputs["sigma"]).ravel()
    ex = exact_costs(D, c["sc"], c["K"], c["q"], c["w"], reference=c["ref"])[0]
    off = replace(D, supervisor=replace(D.supervisor, abort_predicted=False))
    ex_off = exact_costs(off, c["sc"], c["K"], c["q"], c["w"], reference=c["ref"])[0]
    assert ex["n_switches"] == 2 and ex_off["n_switches"] == 1
    sig = np.asarray(m.Y(m.to_z(c["x"]), m.sharpness(3.0e4)))[1]
    assert np.mean(np.abs(sig - sig_ex[:sig.size]) > 0.5) < 1e-3
    assert m.value(c["x"], 3.0e4) == pytest.approx(ex["cost"], rel=5e-3)


@pytest.mark.slow
def test_relaxed_gradient_is_its_own_central_difference_in_every_variable_but_t_p(abort_case):
    """casadi's reverse-mode gradient of the relaxed cost (k = 3e3) against central differences of
    the same relaxed cost at step 1e-4 (z units), in every decision variable of the design with
    abort_predicted, guard_reset and relock_move on: within 1e-3 relative + 1e-7 (the difference's
    truncation error, step^2 / 6 times the third derivative, and its rounding, 1e-16 / 1e-4, are
    far below; measured 2e-8 relative on G_m's, 2e-4 on e2). t_p is left out: each 1e-4 of log t_p
    moves window j's Gaussian end pulse by 0.2 j steps, so the relaxed cost is rugged on that scale
    and its derivative (-145 here) is checked at step 1e-7 instead (test_relaxed_t_p.py)."""
    m, x = abort_case["m"], abort_case["x"]
    k = m.sharpness(3.0e3)
    _, g = m.value_and_grad(x, 3.0e3)
    z0 = m.to_z(x)
    for j in [j for j in range(m.nz) if j != 2]:
        zp, zm = z0.copy(), z0.copy()
        zp[j] += 1e-4
        zm[j] -= 1e-4
        fd = (float(m.J(zp, k)) - float(m.J(zm, k))) / 2e-4
        assert abs(g[j] - fd) <= 1e-3 * abs(fd) + 1e-7, (j, g[j], fd)


@pytest.mark.slow
def test_relock_move_at_the_relaxations_limit():
    """A 15-s training draw (3 of job seed 0, jumps anywhere from 1 s to 13 s) on which relock_move
    acts: the exact run switches 6 times (MRAC locked out after a failed engagement, the lockout
    lifted once the estimate moved 5 %, engaged again at 11.0 s), 4 times without the option. At
    k = 3e4 the relaxed loop follows it on all but 3 % of the steps (measured 2.4 %: the
    re-engagement at 11.0-11.355 s is the one it misses) and its cost is within 3 % of the exact
    one (measured 2.1 %). Before the smooth relock keyed on the lockout in force, the held estimate
    was blended with its initial 0 on a partial lock and the lift cleared the lock at once:
    37.6 % of the steps on the other controller at the same sharpness."""
    c = relaxed_case(ROOT / "designs" / "zhang2005_recommended.toml", 3, duration_s=15.0, jump_time_s=(1.0, 13.0),
                     metric_from_s=0.5)
    D, m = c["D"], c["m"]
    res = run_batch(D, c["sc"], c["K"], mode="hybrid", bumpless=True, backend="casadi", record=("sigma",))
    sig_ex = np.asarray(res.outputs["sigma"]).ravel()
    ex = exact_costs(D, c["sc"], c["K"], c["q"], c["w"], reference=c["ref"])[0]
    off = replace(D, supervisor=replace(D.supervisor, relock_move=0.0))
    assert ex["n_switches"] == 6 and exact_costs(off, c["sc"], c["K"], c["q"], c["w"], reference=c["ref"])[0][
        "n_switches"] == 4
    sig = np.asarray(m.Y(m.to_z(c["x"]), m.sharpness(3.0e4)))[1]
    assert np.mean(np.abs(sig - sig_ex[:sig.size]) > 0.5) < 0.03
    assert m.value(c["x"], 3.0e4) == pytest.approx(ex["cost"], rel=0.03)
