"""sim/deferral.py: engage_check's refreshes that no step can read before the row's next one are
deferred; the run is the eager one bit for bit."""

import dataclasses
from types import SimpleNamespace

import numpy as np
import pytest

from tests.sim.paper_runs import needs_cc
from workbench.design.model import load
from workbench.design.tuning import tuning_spec
from workbench.sim import Scenario, deferral, engage, montecarlo
from workbench.sim.engine import run_batch
from workbench.sim.hinf_ctrl import builtin_controller
from workbench.sim.scenario import exogenous
from workbench.tune import scenarios as gen

TUNED = "designs/zhang2005_tuned.toml"     # the default Monte Carlo's design: engage_check, abort_predicted, guard


@pytest.fixture(scope="module")
def draws():
    d = load(TUNED)
    spec = tuning_spec(d)
    env = d.extra.get("environment")
    scs = [Scenario.from_spec(gen.generate(spec, d.plant, spec.seed, "validate", i), env) for i in range(16)]
    return d, builtin_controller(d), scs, [exogenous(s, d.supervisor.t_p) for s in scs]


def _run(draws, monkeypatch, defer, design=None):
    """The batch on the compiled path as a Monte Carlo task runs it, and the rows its refreshes
    evaluated (spectra)."""
    d, K, scs, sig = draws
    d = design or d
    rows = []
    spectra = engage.EngagePredictor.spectra

    def counted(self, y2, r, k0):
        rows.append(r.size)
        return spectra(self, y2, r, k0)

    monkeypatch.setattr(engage.EngagePredictor, "spectra", counted)
    res = run_batch(d, scs, K, mode="hybrid", bumpless=scs[0].bumpless, backend="compiled",
                    record=montecarlo.SERIES, schedule=False, signals=sig, defer_engage=defer)
    monkeypatch.undo()
    return res, sum(rows)


def _assert_same_run(a, b):
    assert a.status == b.status and a.reasons == b.reasons
    assert a.switch_times_s == b.switch_times_s and a.saturation_time_s == b.saturation_time_s
    for k in montecarlo.SERIES:
        np.testing.assert_array_equal(a.outputs[k], b.outputs[k], err_msg=k)     # bit for bit


@needs_cc
def test_deferred_refreshes_give_the_eager_run_bit_for_bit(draws, monkeypatch):
    """16 draws of the default Monte Carlo (15 s, plant jumps, the supervisor switching): with the
    deferral the refreshes evaluate far fewer rows, and every recorded output, switch time and
    status is the eager run's (every due row evaluated at each refresh) exactly."""
    eager, n_eager = _run(draws, monkeypatch, False)
    lazy, n_lazy = _run(draws, monkeypatch, True)
    assert sum(len(t) for t in eager.switch_times_s) > 0      # the decisions the numbers feed are taken
    assert n_lazy < 0.8 * n_eager                               # (0.56 x on these draws)
    _assert_same_run(eager, lazy)


@needs_cc
def test_deferred_tests_without_abort_predicted_give_the_eager_run(draws, monkeypatch):
    """Without abort_predicted only the rows under H-infinity are refreshed (no qh): the deferral
    skips their tests alone, and the run is the eager one bit for bit."""
    d = draws[0]
    d2 = dataclasses.replace(d, supervisor=dataclasses.replace(d.supervisor, abort_predicted=False))
    eager, n_eager = _run(draws, monkeypatch, False, d2)
    lazy, n_lazy = _run(draws, monkeypatch, True, d2)
    assert 0 < n_lazy < n_eager
    _assert_same_run(eager, lazy)


@needs_cc
def test_a_run_repeated_for_a_missed_deferral_gives_the_eager_run(draws, monkeypatch):
    """The rerun path (a deferred row whose guard could have settled on a run's last step): every
    run that starts with deferred rows reported as having missed all of them is repeated from its
    snapshot with their numbers (the library's rows, fields and RST bookkeeping restored); the
    result is still the eager run bit for bit."""
    eager, _ = _run(draws, monkeypatch, False)
    reruns = []
    missed = deferral.Deferral.missed

    def all_missed(self, s):
        missed(self, s)
        out = np.flatnonzero(self.pending)
        self.pending = np.zeros_like(self.pending)
        reruns.append(out.size)
        return out

    monkeypatch.setattr(deferral.Deferral, "missed", all_missed)
    d, K, scs, sig = draws
    forced = run_batch(d, scs, K, mode="hybrid", bumpless=scs[0].bumpless, backend="compiled",
                       record=montecarlo.SERIES, schedule=False, signals=sig, defer_engage=True)
    assert sum(1 for n in reruns if n) > 10
    _assert_same_run(eager, forced)


def _rule(t_p_steps=418, n_chunks=100, chunk=20):
    h = 5e-4
    L = SimpleNamespace(h=h, guard_p={"h": h, "gate": True, "g_settle": 0.5, "e1": 2e-5, "e_scale": 1e-5})
    N = n_chunks * chunk
    we = np.zeros(N)
    we[t_p_steps - 1::t_p_steps] = 1.0
    return deferral.Deferral(L, we, np.arange(0, N + 1, chunk))


def _state(g_h, e_max):
    return {"g_h": np.array([g_h], float), "e_max": np.array([e_max], float)}


def test_the_rule_defers_only_rows_that_cannot_engage_before_their_next_refresh():
    """Window ends at steps 417, 835, ...; refreshes 200 steps apart; the guard settles past
    0.2 x 0.5 s = 0.1 s of degradation."""
    D = _rule()
    # 200 additions of 5e-4 from 0 are 0.1 + 7e-17: a run of 200 steps is quiet on all but its last
    assert D.reach[199] <= 0.1 < D.reach[200]
    sigma = np.array([0.0, 0.0, 0.0, 1.0, 0.0])
    due = np.array([True, True, True, True, False])
    # rows: degraded now (g_h > 0); confident; not confident; under MRAC; not due
    s = _state([0.01, 0.0, 0.0, 0.0, 0.0], [1e-6, 1e-6, 5e-5, 1e-6, 1e-6])
    # k0 = 400: the window end 417 lies before the next refresh (600); the gate reads e_max there
    out = D.defer(400, 600, sigma, due, s)
    assert out.tolist() == [False, False, True, False, False]
    # k0 = 1000: no window end in [1000, 1200): the confident row too
    D = _rule()
    out = D.defer(1000, 1200, sigma, due, s)
    assert out.tolist() == [False, True, True, False, False]
    # a run longer than the bound covers is not quiet: nothing deferred
    D = _rule()
    assert not D.defer(1000, 1202, sigma, due, s).any()


def test_needed_and_missed_release_the_rows_a_run_could_read():
    D = _rule()
    sigma, due = np.zeros(3), np.ones(3, bool)
    s = _state([0.0, 0.0, 0.0], [1e-6] * 3)
    assert D.defer(1000, 1100, sigma, due, s).all()
    # a later stop: row 1 degraded meanwhile (its guard could settle in the coming run)
    assert D.needed(1100, 1200, _state([0.0, 0.02, 0.0], [1e-6] * 3)).tolist() == [1]
    # after a run: row 2's last step past the threshold (it could have fired there)
    assert D.missed(_state([0.0, 0.0, 0.1000001], [1e-6] * 3)).tolist() == [2]
    assert D.pending.tolist() == [True, False, False]
    # the row's next refresh clears it (and defers it again or not)
    assert not D.defer(1200, 1400, sigma, due, _state([0.05, 0.0, 0.0], [1e-6] * 3))[0]
    assert not D.pending[0]
