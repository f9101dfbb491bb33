"""IPOPT on the recommended design's own supervisor options (workbench.tune.polish) and the
candidates that carry the options' thresholds (payload, key, tuned design file)."""

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from workbench import sim
from workbench.design.model import load, loads
from workbench.design.tuning import tuning_spec
from workbench.errors import FAILED, OK
from workbench.sim.hinf_ctrl import builtin_controller
from workbench.tune import scenarios as tune_scenarios
from workbench.tune.candidates import Candidate, candidate_from_dict
from workbench.tune.objective import CostWeights
from workbench.tune.optimize import propose_candidates
from workbench.tune.polish import THRESHOLD_BOUNDS, TRUST_LOG, polish, step_candidates
from workbench.tune.relaxed import exact_costs, thresholds_of
from workbench.tune.tuned_design import tuned_design_text

ROOT = Path(__file__).resolve().parents[2]
# the recommended design before engage_check / abort_margin / the converged-estimate guard (kept
# verbatim in benchmarks/cases): the options the relaxed model has smooth counterparts of
RECOMMENDED = ROOT / "benchmarks" / "cases" / "zhang2005_recommended_before.toml"


@pytest.fixture(scope="module")
def case():
    D = load(RECOMMENDED)
    ts = replace(tuning_spec(D), duration_s=4.0, jump_time_s=(1.0, 2.0))
    K = builtin_controller(D)
    w = CostWeights.from_spec(ts, D)
    # draw 4: MRAC engaged over 1.0-1.49 s and from 3.0 s (tests/tune/test_gradcheck.py); on a draw
    # without an engagement the relaxed gradient is ~0 in every variable but the held t_p
    sc = [sim.Scenario.from_spec(tune_scenarios.generate(ts, D.plant, 0, "train", 4), D.extra.get("environment"))]
    q = (D.supervisor.e1, D.supervisor.e2, D.supervisor.t_p)
    ref = exact_costs(D, sc, K, q, w, mode="hinf")
    start = Candidate(*q, "paper")
    run, cand = polish(D, ts, K, sc, ref, start, schedule=(1.0e3,), max_iter=3, log=lambda *a: None)
    return dict(D=D, ts=ts, K=K, sc=sc, ref=ref, q=q, run=run, cand=cand, start=start)


def test_ipopt_runs_on_the_recommended_designs_options(case):
    """On the recommended design (immediate fallback, performance monitor, engagement gate) IPOPT
    runs over e1, e2, t_p, G_m's six pole parameters and the two thresholds the options use; the
    record names every parameter before and after, IPOPT's status and iterations, and the exact
    cost of the start and the result on the model's scenario."""
    run, D = case["run"], case["D"]
    assert thresholds_of(D) == ("perf_margin", "engage_margin")
    assert run.status == OK and run.iterations >= 1, (run.status, run.reason)
    assert run.ipopt_status in ("Solve_Succeeded", "Solved_To_Acceptable_Level", "Maximum_Iterations_Exceeded",
                                "Search_Direction_Becomes_Too_Small")
    names = [m["name"] for m in run.moved]
    assert names[:3] == ["e1", "e2", "t_p"] and names[-2:] == ["perf_margin", "engage_margin"] and len(names) == 11
    assert run.start["perf_margin"] == D.supervisor.perf_margin and run.start["e1"] == D.supervisor.e1
    assert any(abs(m["after"] - m["before"]) > 1e-9 * max(1.0, abs(m["before"])) for m in run.moved)
    assert math.isfinite(run.exact_start) and math.isfinite(run.exact_end)
    # the start's exact cost on the model's scenario is the simulator's, independently recomputed
    ex = np.mean([r["cost"] for r in exact_costs(D, case["sc"], case["K"], case["q"], CostWeights.from_spec(
        case["ts"], D), reference=case["ref"])])
    gm = exact_costs(D, case["sc"], case["K"], tuple(case["q"]) + tuple(run.start[n] for n in names[3:9]),
                     CostWeights.from_spec(case["ts"], D), reference=case["ref"])
    # the polish starts at the unity-DC-gain G_m of the family (Eq. 9's rounded gain: DC gain 0.99977)
    assert run.exact_start == pytest.approx(np.mean([r["cost"] for r in gm]), rel=1e-12)
    assert abs(run.exact_start - ex) < 0.05


def test_the_result_stays_in_the_trust_region_and_the_boxes(case):
    """Every variable moves at most TRUST_LOG in log units (e1, e2, t_p, thresholds) or in the
    family's own log parameters (G_m); the thresholds stay inside THRESHOLD_BOUNDS; t_p held at the
    start (on the step grid); e2 >= 1.05 e1."""
    run = case["run"]
    for m in run.moved:
        b, a = m["before"], m["after"]
        step = abs(a - b) if m["name"].startswith("G_m") else abs(math.log(a / b))
        # t_p is snapped to the step grid after IPOPT: half a step more (0.25 ms of 0.5 s)
        assert step <= TRUST_LOG + (1e-3 if m["name"] == "t_p" else 1e-9), m
        if m["name"] in THRESHOLD_BOUNDS:
            lo, hi = THRESHOLD_BOUNDS[m["name"]]
            assert lo * (1 - 1e-9) <= a <= hi * (1 + 1e-9)
    r = run.result
    assert abs(r["t_p"] / 5e-4 - round(r["t_p"] / 5e-4)) < 1e-9 and r["e2"] >= 1.05 * r["e1"] * (1 - 1e-9)
    # polish.HELD: t_p stays at the start (its relaxed gradient disagrees with the exact simulator)
    assert r["t_p"] == run.start["t_p"]


def test_the_proposal_carries_the_thresholds_into_payload_key_and_design_file(case):
    """The proposal is a Candidate with the thresholds (``sup``): its payload has them, its key
    differs from the same point without them, the dict round-trips, and the tuned design file
    writes them into [supervisor] (loaded back: the values IPOPT reached)."""
    c = case["cand"]
    if c is None:
        pytest.skip(f"IPOPT did not move the point: {case['run'].reason}")
    assert c.origin == "relaxed-ipopt" and dict(c.sup).keys() == {"perf_margin", "engage_margin"}
    d = c.as_dict()
    assert d["supervisor"] == {k: float(v) for k, v in c.sup}
    assert candidate_from_dict(dict(d, origin=c.origin)) == c
    assert Candidate(c.e1, c.e2, c.t_p, c.origin, c.gm).key != c.key
    text = tuned_design_text(RECOMMENDED.read_text(encoding="utf-8"), c)
    D2 = loads(text)
    assert D2.supervisor.perf_margin == dict(c.sup)["perf_margin"]
    assert D2.supervisor.engage_margin == dict(c.sup)["engage_margin"]
    assert (D2.supervisor.e1, D2.supervisor.e2, D2.supervisor.t_p) == (c.e1, c.e2, c.t_p)


def test_polish_failure_is_a_status_and_the_batch_optimiser_defers(case):
    """A failure (here: no controller) is status FAILED with the reason, never an exception; the
    batch optimiser of step 3 skips on this design and says that the polish runs instead."""
    run, cand = polish(case["D"], case["ts"], object(), case["sc"], case["ref"], case["start"],
                       log=lambda *a: None)
    assert run.status == FAILED and cand is None and run.reason
    tr = {case["start"]: [{"cost": 1.0, "switch_times_s": []}]}
    skip = propose_candidates(case["D"], tr, spec=case["ts"], seed=0, n_train=1, controller=object(),
                              log=lambda *a: None)
    assert skip.candidates == [] and "workbench.tune.polish" in skip.reason


def test_step_candidates_lie_on_ipopts_move_in_z(case):
    """The fractions of IPOPT's move the job simulates on the pool: at 1 the result, at 1/2 the
    midpoint in z (geometric in e1, e2 and the thresholds, arithmetic in G_m's log parameters), t_p
    as the result's; nothing without a result."""
    run = case["run"]
    one, half = step_candidates(run.start, run.result, (1.0, 0.5))
    assert one.e1 == pytest.approx(run.result["e1"], rel=1e-12) and one.origin == "relaxed-ipopt*1"
    assert half.e1 == pytest.approx(math.sqrt(run.start["e1"] * run.result["e1"]), rel=1e-12)
    assert half.e2 == pytest.approx(math.sqrt(run.start["e2"] * run.result["e2"]), rel=1e-12)
    gm_names = [n for n in run.start if n.startswith("G_m")]
    assert half.gm == pytest.approx([(run.start[n] + run.result[n]) / 2 for n in gm_names], rel=1e-12)
    for n, v in half.sup:
        assert v == pytest.approx(math.sqrt(run.start[n] * run.result[n]), rel=1e-12)
    assert half.t_p == run.result["t_p"] and half.origin == "relaxed-ipopt*0.5"
    assert step_candidates({}, {}) == []
