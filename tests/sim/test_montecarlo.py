"""``python -m workbench simulate DESIGN --monte-carlo N`` (cli/simulate.py, sim/montecarlo.py):
the scenarios are the tuning generator's, each entry is what the simulator gives for that
scenario alone, the store resumes and refuses another job, and the summary counts right."""

import json
import math

import numpy as np
import pytest

from workbench.artefacts import statespace_to_dict
from workbench.cli import simulate as cli
from workbench.design.model import load
from workbench.design.tuning import tuning_spec
from workbench.sim import Scenario, montecarlo, simulate
from workbench.sim.hinf_ctrl import builtin_controller
from workbench.tune import scenarios as gen

DESIGN = "designs/zhang2005.toml"


def _run(out, *extra):
    return cli.main([DESIGN, "--monte-carlo", "4", "--chunk", "2", "--out", str(out), "--controller", "builtin",
                     "--scheduler", "inprocess", "--no-progress", *extra])


@pytest.fixture(scope="module")
def first(tmp_path_factory):
    out = tmp_path_factory.mktemp("mc")
    assert _run(out) == 0
    return out, json.loads((out / "montecarlo.json").read_text())


def test_entries_are_the_generators_scenarios_each_as_simulated_alone(first):
    out, doc = first
    d = load(DESIGN)
    spec = tuning_spec(d)
    assert doc["seed"] == spec.seed and doc["split"] == "validate" and len(doc["scenarios"]) == 4
    assert (out / "montecarlo.png").stat().st_size > 5000
    for i, e in enumerate(doc["scenarios"]):
        s = gen.generate(spec, d.plant, spec.seed, "validate", i)
        assert e["name"] == s.name and e["seed"]["index"] == i and e["seed"]["noise_seed"] == s.noise_seed
        assert e["parameters"]["jumps"] == gen.to_dict(s)["jumps"] and e["outside"] == gen.is_outside(s)
        for k in ("status", "sim_seconds", "isolation", "stroke_m", "switches", "switch_times_s"):
            assert k in e, k
    # independent check of one entry: the same scenario simulated alone (a compiled run does not
    # depend on the batch beside it, bit for bit) gives the entry's numbers
    s0 = gen.generate(spec, d.plant, spec.seed, "validate", 1)
    r = simulate(d, Scenario.from_spec(s0, d.extra.get("environment")), controller=builtin_controller(d),
                 mode="hybrid", bumpless=True)
    e = doc["scenarios"][1]
    assert e["status"] == r.status and e["switch_times_s"] == r.metrics["switch_times_s"]
    assert e["stroke_m"] == float(np.nanmax(np.abs(r.series["x_r"])))
    if r.ok:
        assert e["isolation"] == r.metrics["rms_ratio"]
    sm = doc["summary"]
    assert sm["scenarios"] == 4 and sm["ok"] + sm["failed"] == 4 and sm["computed_this_run"] == 4
    assert sm["sim_seconds"] == pytest.approx(4 * spec.duration_s)
    iso = sorted(float(x["isolation"]) for x in doc["scenarios"] if x["status"] == "ok")
    assert sm["percentiles"]["isolation"]["p50"] == pytest.approx(float(np.median(iso)), rel=1e-15)
    assert sm["percentiles"]["isolation"]["p100"] == iso[-1]


def test_the_same_command_recomputes_nothing(first, capsys):
    out, doc = first
    assert _run(out) == 0
    again = json.loads((out / "montecarlo.json").read_text())
    assert again["summary"]["computed_this_run"] == 0 and again["summary"]["reused"] == 4
    assert again["scenarios"] == doc["scenarios"]


def test_an_interrupted_run_resumes_where_it_stopped(tmp_path, monkeypatch):
    real = montecarlo.run_task
    calls = []

    def dies_on_the_second_task(payload):
        calls.append(1)
        if len(calls) == 2:
            raise KeyboardInterrupt
        return real(payload)

    monkeypatch.setattr(montecarlo, "run_task", dies_on_the_second_task)
    assert _run(tmp_path, "--no-plots") == 4
    assert not (tmp_path / "montecarlo.json").exists()
    monkeypatch.setattr(montecarlo, "run_task", real)
    assert _run(tmp_path, "--no-plots") == 0
    doc = json.loads((tmp_path / "montecarlo.json").read_text())
    assert doc["summary"]["computed_this_run"] == 2 and doc["summary"]["reused"] == 2
    assert not (tmp_path / "montecarlo.png").exists()


@pytest.mark.parametrize("extra, key", [(("--seed", "7"), "seed"), (("--mode", "hinf"), "mode")])
def test_another_job_in_the_same_folder_is_refused(first, capsys, extra, key):
    out, _ = first
    assert _run(out, *extra) == 2
    err = capsys.readouterr().err
    assert "different job" in err and key in err


def test_another_n_is_refused(first, capsys):
    out, _ = first
    rc = cli.main([DESIGN, "--monte-carlo", "5", "--out", str(out), "--controller", "builtin",
                   "--scheduler", "inprocess", "--no-progress"])
    assert rc == 2 and "n: stored 4, now 5" in capsys.readouterr().err


def test_summary_counts_failures_and_ignores_them_in_percentiles():
    rows = [{"name": "a", "status": "ok", "sim_seconds": 1.0, "isolation": 0.5, "stroke_m": 1e-3, "switches": 1},
            {"name": "b", "status": "ok", "sim_seconds": 1.0, "isolation": 0.7, "stroke_m": 3e-3, "switches": 3},
            {"name": "c", "status": "diverged", "reason": "diverged at t = 0.5 s", "sim_seconds": 1.0,
             "isolation": math.nan, "stroke_m": 0.06, "switches": 9}]
    s = montecarlo.summarize(rows)
    assert (s["scenarios"], s["ok"], s["failed"]) == (3, 2, 1)
    assert s["failures"] == [{"name": "c", "status": "diverged", "reason": "diverged at t = 0.5 s"}]
    assert s["percentiles"]["isolation"]["p50"] == pytest.approx(0.6)
    assert s["percentiles"]["stroke_m"]["p100"] == 3e-3
    assert s["percentiles"]["switches"]["p5"] == pytest.approx(1.1)       # 1 + 0.05 (3 - 1)


def test_the_default_runs_on_a_pool_of_processes_with_the_same_entries(first, tmp_path):
    """Without --scheduler the job runs on a pool of worker processes (every core by default; two
    here): the entries are those of the in-process run, number for number (each compiled run does
    not depend on the batch or the process it runs in), and the 4 draws are split into tasks for
    both workers (chunk = min(--chunk, ceil(N / workers)) = 2)."""
    _, doc = first
    rc = cli.main([DESIGN, "--monte-carlo", "4", "--out", str(tmp_path), "--controller", "builtin",
                   "--workers", "2", "--no-progress", "--no-plots"])
    assert rc == 0
    pooled = json.loads((tmp_path / "montecarlo.json").read_text())
    assert pooled["scenarios"] == doc["scenarios"]
    assert pooled["summary"]["computed_this_run"] == 4


def test_every_draw_is_set_against_hinf_alone_on_the_same_draw(first):
    """The hybrid run's entries carry H-inf alone's isolation on the same draw: checked against an
    independent H-inf-alone simulation of one scenario, and vs_hinf is the quotient."""
    _, doc = first
    d = load(DESIGN)
    spec = tuning_spec(d)
    s0 = gen.generate(spec, d.plant, spec.seed, "validate", 2)
    r = simulate(d, Scenario.from_spec(s0, d.extra.get("environment")), controller=builtin_controller(d),
                 mode="hinf", bumpless=True)
    e = doc["scenarios"][2]
    assert e["status_hinf"] == r.status
    if r.ok and e["status"] == "ok":
        assert e["isolation_hinf"] == r.metrics["rms_ratio"]
        assert e["vs_hinf"] == pytest.approx(e["isolation"] / e["isolation_hinf"], rel=1e-15)
    p = doc["summary"]["vs_hinf"]
    v = np.array([x["vs_hinf"] for x in doc["scenarios"]])
    assert p["n_worse_than_hinf"] == int(np.sum(v > 1.0 + montecarlo.SAME_TOL)) and p["worst"]["vs_hinf"] == float(v.max())


def test_paired_summary_counts_amplifying_and_worse_runs():
    """Hand-made rows: a run amplifying where H-inf alone isolates, one amplifying where H-inf alone
    amplifies more (better than H-inf, but > 1), a failed one (vs_hinf = FAILED_RATIO)."""
    rows = [{"name": "a", "status": "ok", "isolation": 0.5, "isolation_hinf": 0.6, "status_hinf": "ok"},
            {"name": "b", "status": "ok", "isolation": 1.5, "isolation_hinf": 0.9, "status_hinf": "ok"},
            {"name": "c", "status": "ok", "isolation": 2.0, "isolation_hinf": 40.0, "status_hinf": "ok"},
            {"name": "d", "status": "diverged", "isolation": math.nan, "isolation_hinf": 0.5,
             "status_hinf": "ok"}]
    for r in rows:
        r.update(sim_seconds=1.0, stroke_m=1e-3, switches=0)
    paired = montecarlo.pair_with_hinf(rows, [{"status": r["status_hinf"], "isolation": r["isolation_hinf"],
                                               "stroke_m": 1e-3} for r in rows])
    assert [p["vs_hinf"] for p in paired] == pytest.approx([0.5 / 0.6, 1.5 / 0.9, 0.05, montecarlo.FAILED_RATIO])
    p = montecarlo.summarize(paired)["vs_hinf"]
    assert (p["n_amplify"], p["n_amplify_hinf"], p["n_amplify_where_hinf_isolates"]) == (3, 1, 2)
    assert p["n_worse_than_hinf"] == 2 and p["worst"]["name"] == "d" and p["verdict"] != "ok"
    assert p["geometric_mean"] == pytest.approx(float(np.exp(np.mean(np.log([0.5 / 0.6, 1.5 / 0.9, 0.05, 20.0])))))


def test_a_draws_entry_does_not_depend_on_the_draws_beside_it():
    """The default Monte Carlo's design (engage_check, abort_predicted, the guard and its robust
    check: the compiled library re-solves, asks for robust checks and stops for the engine's
    refreshes where its batch needs them): a draw's entry, hybrid and paired with H-inf alone, is
    the same bit for bit alone, with companions whose plant jumps and engagements fall elsewhere,
    and at another position in the batch (each lane, pack and reduction is the draw's own)."""
    d = load("designs/zhang2005_tuned.toml")
    spec = tuning_spec(d)
    K = builtin_controller(d)
    base = {"design_path": "designs/zhang2005_tuned.toml", "controller": statespace_to_dict(K),
            "backend": "auto", "mode": "hybrid", "paired": True}

    def entries(idx):
        sc = [gen.generate(spec, d.plant, spec.seed, "validate", i) for i in idx]
        return montecarlo.run_task(dict(base, scenarios=[[s.name, gen.to_table(s)] for s in sc]))

    target = [51, 155]
    alone = [entries([i])[0] for i in target]
    mixed = entries([0, 51, 1, 2, 272, 3, 155])
    again = entries([155, 4, 5, 6, 7, 51])
    assert any(e["switches"] > 0 for e in alone)     # the supervisor acts on these draws
    for a, m, g in zip(alone, (mixed[1], mixed[6]), (again[5], again[0])):
        assert a == m and a == g
    # the task's run (the library asking for the guard's robust checks as its guard could read them)
    # against the recorded run of the same draw (every check evaluated at its re-solve): the same
    for i, a in zip(target, alone):
        sc = Scenario.from_spec(gen.generate(spec, d.plant, spec.seed, "validate", i), d.extra.get("environment"))
        r = simulate(d, sc, controller=K, mode="hybrid", bumpless=sc.bumpless)
        assert a["status"] == r.status and a["switch_times_s"] == r.metrics["switch_times_s"]
        assert a["stroke_m"] == float(np.nanmax(np.abs(r.series["x_r"])))
        assert a["isolation"] == r.metrics["rms_ratio"]
