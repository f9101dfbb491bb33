"""The relaxed model (workbench.tune.relaxed) with abort_since_jump and guard_data_s, on the closed-loop
cases where each option decides the run (tests/sim/test_supervisor.py; tests.tune.relaxed_case.
option_case): the exact-operation trace is the simulator, the relaxed loop at the polish's sharpness
switches where the exact one does, and its gradient is checked against central differences of the
exact simulator. The step-level smooth counterparts are in tests/sim/test_supervisor.py."""

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from workbench import sim
from workbench.artefacts import statespace_from_dict
from workbench.design.model import load
from workbench.design.scenarios import DisturbanceSpec, JumpSpec, TruthComponent, TruthSpec
from workbench.design.tuning import tuning_spec
from workbench.sim.engine import run_batch
from workbench.tune.controller import controller_dict
from workbench.tune.gradcheck import exact_gradient_check
from workbench.tune.objective import CostWeights
from workbench.tune.polish import point_names
from workbench.tune.relaxed import RelaxedModel, exact_costs, thresholds_of

from tests.tune.relaxed_case import option_case

K_POLISH = 3.0e3        # the polish's sharpness (workbench.tune.polish.POLISH_SCHEDULE)


def _exact(c, design):
    return exact_costs(design, c["sc"], c["K"], c["q"], c["w"], reference=c["ref"])[0]


def _sigma(c):
    res = run_batch(c["D"], c["sc"], c["K"], mode="hybrid", bumpless=True, backend="casadi", record=("sigma",))
    return np.asarray(res.outputs["sigma"]).ravel()


@pytest.fixture(scope="module")
def jump_case():
    return option_case("abort_since_jump")


@pytest.fixture(scope="module")
def data_case():
    return option_case("guard_data_s")


@pytest.mark.slow      # a 9.5-s relaxed model and its exact-operation twin (~1 min; 2.5 min on a loaded machine)
def test_abort_since_jump_in_the_relaxed_loop(jump_case):
    """The option decides the run: with it MRAC engages at 7.3 s and stays (1 switch, paired cost
    0.891), without it the abort ends the engagement at 8.3 s (2 switches, 1.124). Traced with exact
    operations the model is the simulator (cost within 1e-9 relative); at k = 3e3 the relaxed sigma
    is within 0.5 of the exact one on all but 0.1 % of the steps (measured: on every step) and the
    relaxed cost within 1 % of the exact one (measured 0.37 %: the smooth supervisor's blends)."""
    c = jump_case
    on, off = _exact(c, c["D"]), _exact(c, c["off"])
    assert on["n_switches"] == 1 and off["n_switches"] == 2 and on["cost"] < off["cost"] - 0.1
    me = RelaxedModel(c["D"], c["sc"], c["K"], c["w"], exact=True, window="gauss", **c["kw"])
    assert me.value(c["x"]) == pytest.approx(on["cost"], rel=1e-9)
    m = c["m"]
    sig = np.asarray(m.Y(m.to_z(c["x"]), m.sharpness(K_POLISH)))[1]
    sig_ex = _sigma(c)
    assert np.mean(np.abs(sig - sig_ex[:sig.size]) > 0.5) < 1e-3
    assert m.value(c["x"], K_POLISH) == pytest.approx(on["cost"], rel=0.01)


@pytest.mark.slow      # a 4-s relaxed model with a truth plant and its exact-operation twin (~1 min loaded)
def test_guard_data_s_in_the_relaxed_loop(data_case):
    """The option decides the run: H-inf alone grows into a saturated oscillation on the delay truth
    plant; with guard_data_s the guard engages MRAC at 3.79 s (1 switch), without it nothing
    engages (paired cost 1: H-inf alone). The exact-operation trace is the simulator (1e-9); at
    k = 3e3 the relaxed loop engages within 10 ms of the exact step (measured 3 ms later: the
    engagement waits for the hand-over test, whose smooth comparison passes a few steps after the
    exact one) and its cost is within 2 % of the exact one (measured 1.3 %)."""
    c = data_case
    on, off = _exact(c, c["D"]), _exact(c, c["off"])
    assert on["n_switches"] == 1 and off["n_switches"] == 0 and off["cost"] == pytest.approx(1.0, abs=1e-9)
    t_on = on["switch_times_s"][0]
    me = RelaxedModel(c["D"], c["sc"], c["K"], c["w"], exact=True, window="gauss", **c["kw"])
    assert me.value(c["x"]) == pytest.approx(on["cost"], rel=1e-9)
    m = c["m"]
    sig = np.asarray(m.Y(m.to_z(c["x"]), m.sharpness(K_POLISH)))[1]
    t_relaxed = float(np.argmax(sig > 0.5)) * m.h
    assert sig.max() > 0.5 and abs(t_relaxed - t_on) < 0.01
    assert m.value(c["x"], K_POLISH) == pytest.approx(on["cost"], rel=0.02)


@pytest.mark.slow      # 28 exact 9.5-s runs and the relaxed gradient (~2 min; ~25 min on a loaded machine)
def test_relaxed_gradient_agrees_with_the_exact_simulator_where_abort_since_jump_decides(jump_case):
    """Central differences of the EXACT simulator at steps 0.02 and 0.005 (log units) in G_m's six
    pole parameters and abort_margin, on the run abort_since_jump keeps on MRAC: the exact runs at
    all four points switch as at the centre in every direction; the exact cost is smooth in all six
    G_m parameters (the two differences within 2 %) and the relaxed gradient at k = 3e3 agrees with
    them within a factor 2, same sign (measured within 0.3 % on five, 0.69 x on log_p_1, the
    smallest at 0.0095), and it is flat in abort_margin in both (the record the option corrects is
    not near the margin's comparison at +-2 %). Measured with every variable
    (tune_ipopt.md): e1 and the other thresholds flat in both, e2 a staircase of 3e-4."""
    c = jump_case
    m = c["m"]
    names = point_names(m)
    var = list(range(3, 9)) + [names.index("abort_margin")]
    r = exact_gradient_check(m, c["x"], k=K_POLISH, steps=(0.02, 0.005), smooth_rtol=0.02, agree_factor=2.0,
                             variables=var, names=[names[j] for j in var])
    rows = {row["name"]: row for row in r["rows"]}
    assert all(row["same_switching"] for row in r["rows"]), r["rows"]
    assert r["n_smooth"] == 6 and r["n_flat"] == 1 and r["n_agree"] == 7, r["rows"]
    assert rows["abort_margin"]["class"] == "flat"


@pytest.mark.slow      # 4 exact 4-s runs with a truth plant (~1 min loaded)
def test_the_exact_cost_is_a_staircase_in_guard_data_s_on_its_case(data_case):
    """On the saturated oscillation guard_data_s decides, the exact cost has no derivative in the
    option's threshold: at steps 0.02 and 0.005 in log guard_data_s the engagement moves to other
    steps (the runs at the four points do not switch as at the centre) and the two differences
    disagree (measured -0.89 and -16.5; the relaxed gradient +6.6): the gradient check classes it a
    staircase, and the polish's trust region and the pool's acceptance rule, not the relaxed
    gradient, bound what IPOPT does with it (measured with every variable: G_m is a staircase
    there too, every threshold the run does not reach flat in both)."""
    c = data_case
    m = c["m"]
    names = point_names(m)
    j = names.index("guard_data_s")
    r = exact_gradient_check(m, c["x"], k=K_POLISH, steps=(0.02, 0.005), smooth_rtol=0.02, agree_factor=2.0,
                             variables=[j], names=["guard_data_s"])
    row = r["rows"][0]
    assert row["class"] == "staircase" and not row["same_switching"], row


def test_the_relaxed_loop_runs_guard_zeros_and_guard_relock_as_the_simulator_does():
    """guard_zeros and guard_relock (and guard_graded) have no decision variable of their own: the tuning
    does not tune them; its relaxed loop runs them (their smooth forms: tests/sim/test_supervisor.py). On
    the shipped tuned design, both on (designs/zhang2005_tuned.toml) and the delay truth
    plant with a jump at 3 s to (1.0, 0.6, 1.0) x nominal (4 s; MRAC engages at 3.55 s out of a degraded
    H-inf, so the prefilter acts): the exact-operation trace is the simulator (cost within 1e-9 relative),
    with the option and without it, and at the polish's k = 3e3 the relaxed cost moves the way the exact
    one does (measured exact 0.837 with, 0.855 without; relaxed 0.934, 0.941: the smooth supervisor's
    blends on this case, with the option or without)."""
    root = Path(__file__).resolve().parents[2]
    D = load(root / "designs" / "zhang2005_tuned.toml")
    assert D.supervisor.guard_zeros and D.supervisor.guard_relock
    nom = np.array(D.plant.theta)
    tr = TruthSpec(components=(TruthComponent(kind="delay", delay_s=0.78e-3, pade_order=3),), name="delay")
    sc = [sim.Scenario(duration_s=4.0, step_s=5e-4, environment=D.extra.get("environment"), truth=tr,
                       metric_window_s=(2.0, 4.0),
                       disturbance=DisturbanceSpec(kind="sine", frequency_hz=(20.0,), amplitude_m_s2=(1.0,)),
                       jumps=(JumpSpec(3.0, *(nom * np.array([1.0, 0.6, 1.0]))),))]
    K = statespace_from_dict(controller_dict(load(root / "designs" / "zhang2005.toml")))
    w = CostWeights.from_spec(tuning_spec(D), D)
    q = (D.supervisor.e1, D.supervisor.e2, D.supervisor.t_p)
    ref = exact_costs(D, sc, K, q, w, mode="hinf")
    thr = thresholds_of(D)
    kw = dict(q_ref=q, tune_G_m=True, thresholds=thr, reference=ref)
    off = replace(D, supervisor=replace(D.supervisor, guard_zeros=()))
    got = {}
    for name, d in (("on", D), ("off", off)):
        ex = exact_costs(d, sc, K, q, w, reference=ref)[0]
        assert ex["n_switches"] == 1 and 3.0 < ex["switch_times_s"][0] < 4.0
        me = RelaxedModel(d, sc, K, w, exact=True, window="gauss", **kw)
        x = list(q) + list(me.family.paper) + [getattr(d.supervisor, t) for t in thr]
        assert me.value(x) == pytest.approx(ex["cost"], rel=1e-9)
        got[name] = (ex["cost"], RelaxedModel(d, sc, K, w, window="gauss", **kw).value(x, K_POLISH))
    assert got["on"][0] < got["off"][0] and got["on"][1] < got["off"][1]
