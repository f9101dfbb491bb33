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


class _Admit:
    """A robustness check that admits every G_m (the rule under test is the pool's, not the check's)."""

    def check(self, gm):
        return {"admissible": True, "reason": ""}


class _Run:
    def __init__(self, results):
        self.results = results


class _PoolJob(_Job):
    """polish_step's job: the stored polish record, and a pool whose paired cost per scenario is a
    function of the candidate (``cost_of(candidate, i)``) instead of a simulation."""

    def __init__(self, rec, cost_of, n_pool):
        super().__init__(rec)
        from workbench.design.tuning import tuning_spec
        self.tspec = tuning_spec(self.design)
        self.cost_of, self.n_pool, self.n_train = cost_of, n_pool, n_pool // 2
        self.base = {"job_seed": 0}
        self.simulated = []

    def reference(self, split, n):
        return [{}] * n

    def tasks(self, cand, prefix, split, n):
        return [(cand, prefix, i) for i in range(n)]

    def run(self, tasks, n, desc):
        self.simulated.append(tasks[0][0].origin)
        return _Run({f"{p}/s{i:04d}": {"cost": self.cost_of(c, i)} for c, p, i in tasks})


def _sel(n_pool, start_costs):
    import numpy as np

    class S:
        best_i = 0
        pooled = {0: [{"cost": c} for c in start_costs]}
        sel_mean = {0: float(np.mean(start_costs))}
        sel_ncap = {0: 0}
        train_mean, train_worst, train_ncap = np.array([1.0]), np.array([1.0]), np.array([0])
        finalists = [0]
        final_check = None
    return S()


def test_the_pool_chooses_the_fraction_of_ipopts_move_and_the_rule_keeps_it_only_beyond_its_noise():
    """The proposal and the points at 1/2 and 1/4 of IPOPT's move (in z) are simulated on the whole
    pool; the lowest pooled mean is taken (here the cost is lowest at half the move: e1 halfway in
    log), and kept only with the paired 95 % interval of the improvement above 0: a 5 % gain on
    every scenario is kept, a gain on half of them and a loss as large on the other half is not."""
    start = Candidate(2e-5, 3.5e-5, 0.5, "refine")
    run_start = {"e1": 2e-5, "e2": 3.5e-5, "t_p": 0.5, "perf_margin": 1.1}
    run_result = {"e1": 3e-5, "e2": 3.5e-5, "t_p": 0.5, "perf_margin": 1.2}
    prop = dict(Candidate(3e-5, 3.5e-5, 0.5, "relaxed-ipopt", None, (("perf_margin", 1.2),)).as_dict(),
                origin="relaxed-ipopt")
    rec = {"start_key": start.key, "proposal": prop, "status": "ok", "reason": "", "ipopt_status": "x",
           "polish_version": POLISH_VERSION, "start": run_start, "result": run_result}
    mid = (2e-5 * 3e-5) ** 0.5

    def steady(c, i):               # 5 % better at half the move, 2 % at the whole, 1 % at a quarter
        gain = {1.0: 0.02, 0.5: 0.05, 0.25: 0.01}[1.0 if "*" not in c.origin else float(c.origin.split("*")[1])]
        return 1.0 - gain

    job = _PoolJob(rec, steady, 40)
    cands = [start]
    sel = _sel(40, [1.0] * 40)
    out = polish_step(job, cands, sel, robust=_Admit(), log=lambda *a: None)
    assert job.simulated == ["relaxed-ipopt", "relaxed-ipopt*0.5", "relaxed-ipopt*0.25"]
    assert out["step_fraction"] == 0.5 and [s["fraction"] for s in out["steps"]] == [1.0, 0.5, 0.25]
    assert cands[-1].e1 == pytest.approx(mid, rel=1e-12) and out["accepted"] and sel.best_i == len(cands) - 1
    assert out["pool_mean_ipopt"] == pytest.approx(0.95)

    def split(c, i):                 # half the scenarios 10 % better, half 9.6 % worse: mean lower, noise
        return 0.9 if i % 2 else 1.096

    job = _PoolJob(rec, split, 40)
    cands, sel = [start], _sel(40, [1.0] * 40)
    out = polish_step(job, cands, sel, robust=_Admit(), log=lambda *a: None)
    assert out["pool_mean_ipopt"] < 1.0 and not out["accepted"] and sel.best_i == 0
