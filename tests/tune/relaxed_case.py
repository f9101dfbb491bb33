"""The relaxed model on one 4-s training scenario of a design, as the job's polish builds it (paired
cost, Gaussian window pulse, G_m and the supervisor thresholds as variables), shared by the
gradient check's tests (test_gradcheck.py) and the supervisor options' (test_relaxed_options.py), and the
closed-loop cases of two options on the tuned design (option_case)."""

from dataclasses import replace
from pathlib import Path

import numpy as np

from workbench import sim
from workbench.artefacts import statespace_from_dict
from workbench.design.model import load
from workbench.design.scenarios import DisturbanceSpec, JumpSpec, TruthComponent, TruthSpec
from workbench.design.tuning import tuning_spec
from workbench.sim.hinf_ctrl import builtin_controller
from workbench.tune import scenarios as tune_scenarios
from workbench.tune.controller import controller_dict
from workbench.tune.objective import CostWeights
from workbench.tune.relaxed import RelaxedModel, exact_costs, thresholds_of

__all__ = ["GM", "relaxed_case", "option_case"]

GM = slice(3, 9)     # the six G_m pole parameters in z = (log e1, log e2, log t_p, g, log thresholds)


def relaxed_case(path, draw, **spec):
    """Training draw ``draw`` of job seed 0 of the design at ``path`` (jumps at 1-2 s, 4 s, the
    ``[tuning]`` spec's fields replaced by ``spec``, those two too), its stand-in H-inf controller, H-inf
    alone's exact rows for the paired cost, and the relaxed model at the design's own point ``x``."""
    D = load(path)
    ts = replace(tuning_spec(D), **dict(dict(duration_s=4.0, jump_time_s=(1.0, 2.0)), **spec))
    K = builtin_controller(D)
    w = CostWeights.from_spec(ts, D)
    sc = [sim.Scenario.from_spec(tune_scenarios.generate(ts, D.plant, 0, "train", draw), D.extra.get("environment"))]
    q = (D.supervisor.e1, D.supervisor.e2, D.supervisor.t_p)
    ref = exact_costs(D, sc, K, q, w, mode="hinf")
    thr = thresholds_of(D)
    kw = dict(q_ref=q, tune_G_m=True, thresholds=thr, reference=ref)
    m = RelaxedModel(D, sc, K, w, window="gauss", **kw)
    x = list(q) + list(m.family.paper) + [getattr(D.supervisor, t) for t in thr]
    return dict(D=D, sc=sc, K=K, w=w, kw=kw, q=q, thr=thr, ref=ref, m=m, x=x)


def option_case(which):
    """The closed-loop cases of ``[supervisor] abort_since_jump`` (``"abort_since_jump"``) and
    ``guard_data_s`` (``"guard_data_s"``) of tests/sim/test_supervisor.py on
    the tuned design before the observer hand-back (benchmarks/cases/zhang2005_tuned_before_observer.toml), with
    the design's H-inf controller: the scenario, the design
    without the option, H-inf alone's rows and the relaxed model as the polish builds it at the
    design's point ``x``.

    * abort_since_jump: an 8-25 Hz band, estimates 22 % off, a jump at 6.59 s; 9.5 s.
    * guard_data_s: the 0.78 ms delay truth plant (Pade 3), a 20 Hz sine and a jump at 3 s to
      (0.6 a1, 0.6 a2, 1.4 b): H-inf alone grows into a saturated oscillation; 4 s.
    """
    # the tuned design these cases were found on (before its G_m zeros moved and the observer hand-back and
    # engage_stroke were switched on; the shipped design takes other switching paths on them)
    D = load(Path(__file__).resolve().parents[2] / "benchmarks" / "cases" / "zhang2005_tuned_before_observer.toml")
    env = D.extra.get("environment")
    if which == "abort_since_jump":
        sc = sim.Scenario(duration_s=9.5, step_s=5e-4, environment=env, noise_seed=808199744,
                          theta0=(360.97, 111690.7, 6020.6), metric_window_s=(2.0, 9.5),
                          disturbance=DisturbanceSpec(kind="random", band_hz=(8.0, 25.0), rms_m_s2=1.331,
                                                      seed=1181427001),
                          jumps=(JumpSpec(6.587, 290.97, 76842.2, 5396.4),))
        off = replace(D, supervisor=replace(D.supervisor, abort_since_jump=False))
    elif which == "guard_data_s":
        nom = np.array(D.plant.theta)
        tr = TruthSpec(components=(TruthComponent(kind="delay", delay_s=0.78e-3, pade_order=3),), name="delay")
        sc = sim.Scenario(duration_s=4.0, step_s=5e-4, environment=env, truth=tr, metric_window_s=(2.0, 4.0),
                          disturbance=DisturbanceSpec(kind="sine", frequency_hz=(20.0,), amplitude_m_s2=(1.0,)),
                          jumps=(JumpSpec(3.0, *(nom * np.array([0.6, 0.6, 1.4]))),))
        off = replace(D, supervisor=replace(D.supervisor, guard_data_s=0.0))
    else:
        raise ValueError(which)
    K = statespace_from_dict(controller_dict(load(Path(__file__).resolve().parents[2] / "designs" / "zhang2005.toml")))
    w = CostWeights.from_spec(tuning_spec(D), D)
    q = (D.supervisor.e1, D.supervisor.e2, D.supervisor.t_p)
    ref = exact_costs(D, [sc], K, q, w, mode="hinf")
    thr = thresholds_of(D)
    kw = dict(q_ref=q, tune_G_m=True, thresholds=thr, reference=ref)
    m = RelaxedModel(D, [sc], K, w, window="gauss", **kw)
    x = list(q) + list(m.family.paper) + [getattr(D.supervisor, t) for t in thr]
    return dict(D=D, off=off, sc=[sc], K=K, w=w, kw=kw, q=q, thr=thr, ref=ref, m=m, x=x)
