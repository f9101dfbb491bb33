"""Step 4c of the tuning job (workbench.tune.job_polish): which designs get the IPOPT polish, the
decision when it proposes nothing, and the report entry. The polish itself is tested in
tests/tune/test_polish.py; a whole job with it is the benchmark (benchmarks/bench_tune_ipopt.py)."""

from dataclasses import replace
from pathlib import Path

import pytest

from workbench.design.model import load
from workbench.tune.candidates import Candidate
from workbench.tune.job_polish import POLISH_ID, POLISH_VERSION, informative_indices, polish_report, polish_step, polish_wanted

ROOT = Path(__file__).resolve().parents[2]


def test_polish_runs_on_the_designs_with_the_supervisor_options():
    """The recommended design (immediate fallback, performance monitor) gets it; the paper's
    scheme keeps the batch optimiser of step 3; either option alone is enough."""
    rec = load(ROOT / "designs" / "zhang2005_recommended.toml")
    paper = load(ROOT / "designs" / "zhang2005.toml")
    assert polish_wanted(rec) and not polish_wanted(paper)
    one = replace(paper, supervisor=replace(paper.supervisor, performance_monitor=True))
    assert polish_wanted(one)


class _Store:
    def __init__(self, rec):
        self.rec = rec

    def get(self, key):
        return self.rec if key == POLISH_ID else None


class _Job:
    """The attributes polish_step reads before it would run anything."""

    def __init__(self, rec):
        self.design = load(ROOT / "designs" / "zhang2005_recommended.toml")
        self.tspec = None
        self.store = _Store(rec)


class _Sel:
    best_i = 0


def test_a_stored_record_without_proposal_is_reported_not_rerun():
    """A resumed job finds the polish's record in the store (same start point): nothing is rerun,
    and a record without a proposal says why nothing was evaluated."""
    start = Candidate(2e-5, 3.5e-5, 0.5, "paper")
    rec = {"start_key": start.key, "proposal": None, "status": "ok", "reason": "IPOPT ended at its start",
           "ipopt_status": "Solve_Succeeded", "polish_version": POLISH_VERSION}
    out = polish_step(_Job(rec), [start], _Sel(), robust=None, log=lambda *a: None)
    assert out["accepted"] is False and out["candidate_index"] is None
    assert out["decision"].startswith("nothing to evaluate") and "ended at its start" in out["decision"]


def test_report_entry_without_a_proposal():
    assert polish_report(None, [], None, 0, 0, {}, 0, 0) is None
    rec = {"status": "failed", "reason": "x", "candidate_index": None, "rounds": [{"k": 1e3}]}
    out = polish_report(None, [], rec, 0, 0, {}, 0, 0)
    assert out["selected"] == "derivative-free" and "held_out" not in out and out["rounds"] == [{"k": 1e3}]




def test_the_polish_trains_on_the_pools_quantiles_where_the_supervisor_decides():
    """Among the runs that left H-inf (cost not exactly 1: otherwise no gradient) and are not at
    the cost cap, the ones at the ranks (j + 1/2) m / n of the cost order: the pool's quantiles,
    not its extremes; the pool's first scenarios fill up a pool without enough of them."""
    costs = [1.0, 0.8, 1.0, 20.0, 1.05, 0.6, 1.01, 1.0]
    assert informative_indices(costs, 4, 20.0) == [1, 4, 5, 6]
    assert informative_indices(costs, 2, 20.0) == [1, 4]          # ranks 1 and 3 of 0.6, 0.8, 1.01, 1.05
    assert informative_indices([1.0, 1.0, 0.9, 20.0], 3, 20.0) == [0, 1, 2]
    ten = [0.5 + 0.1 * i for i in range(10)]                        # index i has rank i (1.0 at i = 5 left out)
    assert informative_indices(ten, 3, 20.0) == [1, 4, 8]          # ranks 1, 4, 7 of the nine live ones
