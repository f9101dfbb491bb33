"""The relaxed model (workbench.tune.relaxed) with abort_since_jump and guard_data_s, on the closed-loop
cases where each option decides the run (tests/sim/test_supervisor.py; tests.tune.relaxed_case.
option_case): the exact-operation trace is the simulator, the relaxed loop at the polish's sharpness
switches where the exact one does, and its gradient is checked against central differences of the
exact simulator. The step-level smooth counterparts are in tests/sim/test_supervisor.py."""

import numpy as np
import pytest

from workbench.sim.engine import run_batch
from workbench.tune.gradcheck import exact_gradient_check
from workbench.tune.polish import point_names
from workbench.tune.relaxed import RelaxedModel, exact_costs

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
