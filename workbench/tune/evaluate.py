"""Task functions run by the batch workers.

A task payload is plain data::

    {"design_path": str, "design_hash": str, "job_seed": int,
     "split": "train" | "validate", "index": int,
     "candidate": {"e1": float, "e2": float, "t_p": float[, "G_m": [float, ...]]},
     "controller": statespace_to_dict(K) or None
     [, "mode": "hybrid" | "hinf" | "mrac"]        # default "hybrid"
     [, "reference": [row of H-inf alone per index]]}

``reference`` (the stored rows of H-inf alone on the same scenarios, tasks
``ref/<split>/hinf/sNNNN`` of the job) makes the cost paired
(:mod:`workbench.tune.objective`).

The worker rebuilds the design (cached per process, checked against
``design_hash``), the scenario (from the seeds, :mod:`workbench.tune.scenarios`)
and the controller (from its matrices, cached per process), runs the exact
simulator and returns the cost breakdown of :mod:`workbench.tune.objective`.

:func:`synthetic_task` is a cheap, deterministic stand-in with the same
payload and result shape; tests and dry runs inject it instead of the
simulator so that the batch/store/CLI machinery is tested on its own.
"""

from __future__ import annotations

import functools
import hashlib
import importlib.util
import json
import math
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from workbench import sim
from workbench.artefacts import sources_hash, statespace_from_dict
from workbench.design.model import design_hash, load
from workbench.design.reference_model import ReferenceModelFamily
from workbench.design.tuning import tuning_spec
from workbench.errors import FAILED, OK
from workbench.tune import scenarios as _scen
from workbench.tune.objective import CostWeights, band_of, cost, dominant_frequency_hz, metrics_from_result, post_jump_ratio

__all__ = ["SUPERVISOR_THRESHOLDS", "evaluate_task", "synthetic_task", "simulate_candidate", "design_with", "load_cached", "code_hash",
           "cost_row", "scenario_info", "controller_from_payload", "CODE_FILES"]

# The sources a task's result depends on, besides the design file and the controller
# matrices (both hashed on their own): the simulator, the design layer that builds the
# Design it runs, the realizations, the scenario generator, the objective, this module, the
# status vocabulary and the controller's (de)serialization. Relative to the package root.
CODE_FILES = ("sim/*.py", "design/*.py", "lti/realize.py", "tune/scenarios.py", "tune/objective.py",
              "tune/evaluate.py", "errors.py", "artefacts.py")


@functools.lru_cache(maxsize=1)
def code_hash() -> str:
    """Hash of the sources a task's result depends on (:data:`CODE_FILES`).

    Recorded in the store's meta (results of another simulator version are
    refused) and checked by every worker against the parent's value. Only
    file contents enter, as a sorted list of per-file hashes: moving or
    renaming a module without changing its text is not a new hash.
    """
    return sources_hash(Path(__file__).resolve().parents[1], CODE_FILES)


def _check_code(payload) -> None:
    want = payload.get("code_hash")
    if want is not None and want != code_hash():
        raise RuntimeError(f"this worker runs other simulator/objective code (hash {code_hash()}) than the "
                           f"job was started with ({want}); the source changed during the job; rerun")


@functools.lru_cache(maxsize=8)
def load_cached(design_path: str, expected_hash: str | None = None):
    """``(Design, TuningSpec)`` of a design file, once per process.

    Raises
    ------
    RuntimeError
        The file's design hash is not ``expected_hash`` (it changed during the job).
    """
    design = load(design_path)
    if expected_hash is not None and design_hash(design) != expected_hash:
        raise RuntimeError(f"design file {design_path} changed during the job "
                           f"(hash {design_hash(design)} != {expected_hash})")
    return design, tuning_spec(design)


@functools.lru_cache(maxsize=4)
def _controller(key: str, text: str):
    return statespace_from_dict(json.loads(text))


def controller_from_payload(d):
    """The controller of a payload (``statespace_to_dict`` form; None: none), cached per process."""
    if d is None:
        return None
    text = json.dumps(d, sort_keys=True)
    return _controller(hashlib.sha256(text.encode()).hexdigest(), text)


SUPERVISOR_THRESHOLDS = ("perf_margin", "perf_settle_s", "engage_margin", "guard_ratio", "guard_settle_s",
                         "guard_converged", "abort_margin", "relock_move", "guard_data_s")


def design_with(design, e1: float, e2: float, t_p: float, G_m=None, supervisor=None):
    """The design with the supervisor's e1, e2, t_p replaced (Sec. 6.1) and,
    when ``G_m`` (parameters of :class:`~workbench.design.reference_model.ReferenceModelFamily`
    through the design's own G_m) is given, the reference model of Eq. 9
    replaced by the unity-DC-gain model at those parameters; ``supervisor``: a dict of the
    options' thresholds (:data:`SUPERVISOR_THRESHOLDS`) replaced too."""
    extra = dict(supervisor or {})
    bad = sorted(set(extra) - set(SUPERVISOR_THRESHOLDS))
    if bad:
        raise ValueError(f"unknown supervisor thresholds {bad}; expected some of {list(SUPERVISOR_THRESHOLDS)}")
    d = replace(design, supervisor=replace(design.supervisor, e1=float(e1), e2=float(e2), t_p=float(t_p),
                                           **{k: float(v) for k, v in extra.items()}))
    if G_m is not None:
        fam = ReferenceModelFamily.from_tf(design.mrac.G_m)
        if len(G_m) != fam.n:
            raise ValueError(f"G_m parameters: expected {fam.n} ({', '.join(fam.names)}), got {len(G_m)}")
        d = replace(d, mrac=replace(design.mrac, G_m=fam.tf(G_m)))
    return d


def _backend(payload) -> str:
    b = payload.get("backend", "auto")
    if b != "auto":
        return b
    # the simulator's own choice (workbench.sim.engine.resolve_backend): the generated-C path
    # where casadi and a C compiler are present, casadi's VM without a compiler; casadi itself
    # is an optional dependency, the numpy reference runs without it
    return "auto" if importlib.util.find_spec("casadi") is not None else "numpy"


def _indices(payload) -> list:
    return list(payload["indices"]) if "indices" in payload else [int(payload["index"])]


def simulate_candidate(payload):
    """Run the exact simulator for one payload (``index`` or ``indices``,
    simulated side by side with ``simulate_batch``).

    Returns
    -------
    (list of SimResult, list of ScenarioSpec, Design)
    """
    design, tspec = load_cached(payload["design_path"], payload.get("design_hash"))
    scs = [_scen.generate(tspec, design.plant, payload["job_seed"], payload["split"], i)
           for i in _indices(payload)]
    c = payload["candidate"]
    d = design_with(design, c["e1"], c["e2"], c["t_p"], c.get("G_m"), c.get("supervisor"))
    K = controller_from_payload(payload.get("controller"))
    env = design.extra.get("environment")
    S = [sim.Scenario.from_spec(sc, env) for sc in scs]
    res = sim.simulate_batch(d, S, controller=K, mode=payload.get("mode", "hybrid"), bumpless=tspec.bumpless,
                             backend=_backend(payload))
    return list(res), scs, d


def cost_row(res, w: CostWeights, theta_nom, reference=None, scenario=None, design=None) -> dict:
    """The cost breakdown of one simulator result (:func:`workbench.tune.objective.cost`,
    paired with ``reference``, H-inf alone's row on the same scenario) with its
    switch times, the two wrong-controller times and, given the scenario spec, its
    dominant disturbance frequency, band, whether it is outside the plant box and
    nu (:func:`workbench.tune.scenarios.uncertainty_excess`) of its jumps."""
    m = metrics_from_result(res, w, theta_nom)
    out = cost(m, w, reference)
    out["switch_times_s"] = m.get("switch_times_s", [])
    for k in ("mrac_unconverged_s", "hinf_converged_s"):
        if k in m:
            out[k] = m[k]
    if scenario is not None:
        out.update(scenario_info(scenario, w, design))
        xdd, zdd = (getattr(res, k, None) for k in ("xdd", "zdd"))
        if xdd is not None and getattr(res, "t", None) is not None:
            out["post_jump_rms_ratio"] = post_jump_ratio(res.t, xdd, zdd, [j.time_s for j in scenario.jumps])
    return out


def scenario_info(sc, w: CostWeights, design=None) -> dict:
    """``f_dom_hz``, ``band``, ``outside`` and (with the design) ``nu`` of a scenario spec."""
    f = dominant_frequency_hz(sc.disturbance)
    out = {"f_dom_hz": f, "band": band_of(f, w.band_split_hz), "outside": _scen.is_outside(sc)}
    if design is not None:
        nus = [_scen.uncertainty_excess(design, j.phys) for j in sc.jumps]
        out["nu"] = float(max(nus)) if nus else 0.0
    return out


def evaluate_task(payload):
    """Cost of one candidate (or of H-inf / MRAC alone, ``mode``) on one scenario
    (``index``: returns a dict) or on several side by side (``indices``: returns a
    list of dicts), through the exact simulator; paired with ``reference`` when
    the payload has it."""
    _check_code(payload)
    design, tspec = load_cached(payload["design_path"], payload.get("design_hash"))
    w = CostWeights.from_spec(tspec, design)
    idx = _indices(payload)
    refs = payload.get("reference") or [None] * len(idx)
    scs = [_scen.generate(tspec, design.plant, payload["job_seed"], payload["split"], i) for i in idx]
    try:
        results, _, _ = simulate_candidate(payload)
        rows = [cost_row(r, w, design.plant.theta, ref, sc, design) for r, ref, sc in zip(results, refs, scs)]
    except (FloatingPointError, np.linalg.LinAlgError, OverflowError) as exc:
        rows = [dict(cost(dict(status=f"{FAILED}: {type(exc).__name__}"), w, ref), error=str(exc)[:200],
                     **scenario_info(sc, w, design)) for ref, sc in zip(refs, scs)]
    return rows if "indices" in payload else rows[0]


def synthetic_task(payload) -> dict:
    """A cheap deterministic stand-in for :func:`evaluate_task` (tests, dry runs).

    The cost is a smooth bowl in (log e1, log(e2/e1), t_p) whose minimum is
    moved by a per-scenario offset drawn from the scenario's seeds, plus a
    bump term growing with the number of jumps. It does not simulate
    anything. ``payload["sleep_s"]`` (optional) makes each task that slow.
    """
    if "indices" in payload:
        return [synthetic_task(dict({k: v for k, v in payload.items() if k != "indices"}, index=i))
                for i in payload["indices"]]
    if payload.get("sleep_s"):
        time.sleep(float(payload["sleep_s"]))
    rng = np.random.default_rng(np.random.SeedSequence(
        int(payload["job_seed"]), spawn_key=(_scen.SPLIT_KEY[payload["split"]], int(payload["index"]))))
    off = rng.normal(0.0, 0.15, size=3)
    f_dom = float(np.exp(rng.uniform(0.0, math.log(20.0))))
    info = {"f_dom_hz": f_dom, "band": band_of(f_dom, 8.0), "outside": False}
    ref_rms = 0.8 + 0.1 * off[0]
    mode = payload.get("mode", "hybrid")
    if mode != "hybrid":     # H-inf alone: the reference (cost 1); MRAC alone: 1.1 x worse
        rms = ref_rms * (1.0 if mode == "hinf" else 1.1)
        return dict(cost=rms / ref_rms, isolation=rms / ref_rms, rms_ratio=rms, bump=0.0, stroke_m=1e-3,
                    wrong_fraction=0.0, wrong_time_available=False, n_switches=0, mrac_share=float(mode == "mrac"),
                    failed=False, status=OK, **info)
    c = payload["candidate"]
    x = math.log10(c["e1"] / 1.0e-5) - 0.2 - off[0]
    y = math.log(c["e2"] / c["e1"]) - math.log(1.6) - off[1]
    z = (c["t_p"] - 0.3 - 0.1 * off[2]) / 0.3
    rms = 0.3 + 0.2 * x * x + 0.4 * y * y + 0.1 * z * z
    bump = 0.02 * (1 + int(rng.integers(0, 3)))
    iso = rms / ref_rms
    return dict(cost=iso + bump, isolation=iso, rms_ratio=rms, bump=bump, stroke_m=1e-3, wrong_fraction=0.0,
                wrong_time_available=False, n_switches=1, mrac_share=0.5, failed=False, status=OK, **info)
