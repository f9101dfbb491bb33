"""designs/zhang2005_tuned.toml: the tuned design written by the default tuning run on
designs/zhang2005_recommended.toml loads, synthesizes and validates."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from workbench import pipeline
from workbench.artefacts import statespace_from_dict
from workbench.design.model import load
from workbench.errors import OK
from workbench.sim.api import simulate_batch
from workbench.sim.mrac import rst_solve
from workbench.sim.plant import plant_class
from workbench.sim.reference import reference_tf
from workbench.sim.scenario import Scenario
from workbench.tune import scenarios as tune_scenarios
from workbench.tune.controller import controller_dict
from workbench.tune.robust import box_points

ROOT = Path(__file__).resolve().parents[2]
TUNED = ROOT / "designs" / "zhang2005_tuned.toml"
RECOMMENDED = ROOT / "designs" / "zhang2005_recommended.toml"


def test_tuned_design_loads_synthesizes_and_validates():
    d, rec = load(TUNED), load(RECOMMENDED)
    # only the tuned values differ from the recommended design: the supervisor / estimator options stay on,
    # and the hand-back is the observer's (sim/bumpless.py), the stroke test on (sim/engage.py)
    assert d.plant == rec.plant and d.weights == rec.weights
    assert d.bumpless == replace(rec.bumpless, handback="observer") and rec.bumpless.handback == "latent"
    assert d.supervisor.engage_stroke == 0.4 and rec.supervisor.engage_stroke == 0.0
    assert d.mrac.projection == rec.mrac.projection
    # the held-out analysis (docs/heldout_worst.md): a tighter re-solve step, a fast monitor that reads a
    # random band's 0.25 s swing as no failure, and an earlier retry after a lockout
    assert (d.mrac.rst_max_step, rec.mrac.rst_max_step) == (0.0175, 0.02)
    assert (d.supervisor.perf_margin, rec.supervisor.perf_margin) == (1.15, 1.1)
    assert (d.supervisor.relock_move, rec.supervisor.relock_move) == (0.02, 0.05)
    assert (d.supervisor.immediate_fallback, d.supervisor.performance_monitor) == \
        (rec.supervisor.immediate_fallback, rec.supervisor.performance_monitor)
    assert 0 < d.supervisor.e1 < d.supervisor.e2 and d.supervisor.t_p > 0
    res = pipeline.run(d, riccati=False, analysis=False, validate=True)
    assert res.exit_code == 0, res.failure
    assert res.validation and all(v["status"] == OK for v in res.report()["validation"].values())


GM_ZEROS = ROOT / "benchmarks" / "cases" / "zhang2005_tuned_gm_zeros.toml"
# the tuned design before its G_m zeros moved (the paper's -1.6, -100 rad/s)
BEFORE = ROOT / "benchmarks" / "cases" / "zhang2005_tuned_before_observer.toml"


def _value(tf, s):
    return tf.gain * np.prod([s - z for z in tf.zeros]) / np.prod([s - p for p in tf.poles])


def test_moving_the_tuned_g_m_zeros_changes_only_the_rst_feedforward_and_the_isolation_it_asks_for():
    """The candidate of benchmarks/bench_gm_zeros.py keeps the tuned G_m's poles and moves its zeros
    (-1.6, -100 -> -1.2, -130 rad/s). The zeros enter only T = B_m / b: at every corner and the centre of
    the plant box R and S are those of the tuned design before. What they change is the MRAC's isolation
    with exact estimates, |1 + s^2 G_m G_ref BP| (Sec. 4): lower from 3 to 8 Hz, higher at 20 Hz. The
    shipped tuned design has the candidate's G_m."""
    d, b = load(GM_ZEROS), load(BEFORE)
    assert load(TUNED).mrac.G_m == d.mrac.G_m
    assert sorted(d.mrac.G_m.poles, key=lambda p: (p.real, p.imag)) == \
        sorted(b.mrac.G_m.poles, key=lambda p: (p.real, p.imag))
    # the loader's unity-DC-gain rule holds to 1e-2; the shipped gains are exact to rounding
    assert abs(d.mrac.G_m.dc_gain() - 1.0) < 1e-12 and abs(b.mrac.G_m.dc_gain() - 1.0) < 1e-12
    theta = box_points(d.tuning)
    coef = plant_class(d.plant).coefficients(theta)
    Rd, Sd, Td, okd = rst_solve(coef, d)
    Rb, Sb, Tb, okb = rst_solve(coef, b)
    assert okd.all() and okb.all()
    # the same linear solve with the same right-hand side (A_m A_o): equal to the solve's rounding
    np.testing.assert_allclose(Rd, Rb, rtol=1e-9)
    np.testing.assert_allclose(Sd, Sb, rtol=1e-9)
    assert not np.allclose(Td, Tb, rtol=1e-3)
    H = reference_tf(d, "eq2")
    iso = {n: {f: abs(1 + (2j * np.pi * f) ** 2 * _value(g.mrac.G_m, 2j * np.pi * f) * _value(H, 2j * np.pi * f))
               for f in (3.0, 5.0, 8.0, 20.0)} for n, g in (("zeros", d), ("tuned", b))}
    for f in (3.0, 5.0, 8.0):
        assert iso["zeros"][f] < 0.95 * iso["tuned"][f], f
    assert iso["zeros"][20.0] > iso["tuned"][20.0]      # the price (docs/reference_model_zeros.md)


BEFORE_HELDOUT = ROOT / "benchmarks" / "cases" / "zhang2005_tuned_before_heldout.toml"


@pytest.mark.slow   # six compiled 15 s runs (H-inf alone, the design before, the shipped one; ~30 s on a warm cache)
def test_the_held_out_worst_engagements_no_longer_cost_more_than_hinf_alone():
    """docs/heldout_worst.md, on two of the tuning job's held-out scenarios (default job, seed 0, split
    validate). validate-0078 (a 133 Hz valve truth plant): the engagement at 2.5 s ran the RST on an
    estimate chattering 1-2 % between re-solves on the plant box's bound, each re-solve a kick in u (5.1 x
    H-inf alone's x'' energy over the next 0.5 s); rst_max_step 1.75 % instead of 2 % ends such
    engagements on the first move and relock_move 2 % instead of 5 % retries sooner. validate-0052 (a
    1-2.7 Hz band): the fast monitor at perf_margin 1.1 locked out, at 1.295 s, an engagement that pays.
    The ratios (RMS of x'' over z'' from 2 s, each over H-inf alone's on the same scenario) must go from
    above 1.02 / at 1 (within 0.5 %: no engagement that counts) to below 1: 0.995 and 0.9 (measured 0.986
    and 0.782; the margin is for a changed rounding of the compiled path moving a switch by a step)."""
    rec = load(RECOMMENDED)
    env = rec.extra.get("environment")
    scs = [Scenario.from_spec(tune_scenarios.generate(rec.tuning, rec.plant, 0, "validate", i), env) for i in (78, 52)]
    assert [s.name for s in scs] == ["validate-0078", "validate-0052"] and scs[0].truth is not None
    K = statespace_from_dict(controller_dict(load(ROOT / "designs" / "zhang2005.toml")))
    ratio = {}
    for name, path, mode in (("hinf", RECOMMENDED, "hinf"), ("before", BEFORE_HELDOUT, "hybrid"), ("after", TUNED, "hybrid")):
        runs = [simulate_batch(load(path), [sc], controller=K, mode=mode, backend="auto")[0] for sc in scs]
        assert all(r.ok for r in runs), name
        ratio[name] = np.array([r.metrics["rms_ratio"] for r in runs])
    before, after = ratio["before"] / ratio["hinf"], ratio["after"] / ratio["hinf"]
    assert before[0] > 1.02 and abs(before[1] - 1.0) < 5e-3, before
    assert after[0] < 0.995 and after[1] < 0.9, after
