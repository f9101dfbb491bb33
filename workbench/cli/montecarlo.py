"""``simulate DESIGN --monte-carlo N --out DIR``: N scenarios of the design's ``[tuning]`` box,
each draw also run with H-inf alone (the summary's ``vs_hinf``), batched on the compiled simulator, on every core of the machine by default (a pool of
``--workers`` processes, :func:`workbench.tune.batch.run_tasks` ``scheduler="processes"``), resumable (see :mod:`workbench.cli.simulate` for the options).
"""

from __future__ import annotations

import hashlib
import io
import json
import math
import os
import time
from pathlib import Path

from workbench.artefacts import atomic_write_bytes, atomic_write_json, statespace_to_dict
from workbench.cli.common import pyplot
from workbench.design.model import design_hash
from workbench.design.tuning import tuning_spec
from workbench.sim import montecarlo
from workbench.tune import scenarios as scenario_generator
from workbench.tune.batch import run_tasks
from workbench.tune.store import ResultStore

__all__ = ["run"]


def run(design, K, src, a) -> dict:
    """Run (or resume) the Monte Carlo job of the command line ``a`` in ``a.out``; returns the
    ``montecarlo.json`` document (also written there, with the histogram PNG unless --no-plots)."""
    t0, c0 = time.perf_counter(), time.process_time()
    n, out = a.monte_carlo, Path(a.out)
    if n < 1 or a.chunk < 1:
        raise ValueError(f"--monte-carlo and --chunk must be positive, got {n} and {a.chunk}")
    spec = tuning_spec(design)
    seed = spec.seed if a.seed is None else a.seed
    mode = a.mode or "hybrid"
    specs = [scenario_generator.generate(spec, design.plant, seed, "validate", i) for i in range(n)]
    kdict = statespace_to_dict(K)
    # every draw is also run with H-inf alone (same draws, same K): the summary sets each run against it
    paired = mode != "hinf"
    meta = {"kind": "montecarlo", "design_hash": design_hash(design), "seed": seed, "n": n, "mode": mode,
            "paired_with_hinf": paired,
            "controller": hashlib.sha256(json.dumps(kdict, sort_keys=True).encode()).hexdigest()[:16]}
    base = {"design_path": str(Path(a.design).resolve()), "design_hash": meta["design_hash"], "controller": kdict,
            "backend": "auto", "mode": mode, "paired": paired}
    workers = a.workers if a.workers else (os.cpu_count() or 1)
    if workers < 1:
        raise ValueError(f"--workers must be positive, got {workers}")
    # at most --chunk scenarios a task, and enough tasks for every worker
    chunk = min(a.chunk, max(1, math.ceil(n / workers)))
    # each draw's plain dict once: its task's table and its entry's parameters are made from it
    # (dataclasses.asdict of 1024 scenarios twice cost ~0.2 s of the command)
    as_dicts = [scenario_generator.to_dict(s) for s in specs]
    tasks = []
    for i in range(0, n, chunk):
        group = specs[i:i + chunk]
        tasks.append((tuple(s.name for s in group),
                      dict(base, scenarios=[[s.name, scenario_generator.to_table(s, d)]
                                            for s, d in zip(group, as_dicts[i:i + chunk])])))
    with ResultStore(out, meta) as store:
        res = run_tasks(tasks, montecarlo.run_task, store, scheduler=a.scheduler, n_workers=workers,
                        progress=not a.no_progress, desc="monte carlo")
    entries = []
    for i, s in enumerate(specs):
        e = dict(res.results[s.name])
        params = as_dicts[i]
        entries.append({"name": s.name, "seed": {"job_seed": seed, "split": "validate", "index": i,
                                                 "noise_seed": s.noise_seed, "disturbance_seed": s.disturbance.seed},
                        "outside": scenario_generator.is_outside(s),
                        "parameters": {k: params[k] for k in ("theta0", "jumps", "disturbance", "duration_s",
                                                                "step_s")}, **e})
    summary = montecarlo.summarize(entries)
    summary.update(computed_this_run=res.computed, reused=res.skipped, wall_seconds=time.perf_counter() - t0,
                   cpu_seconds_this_process=time.process_time() - c0)
    doc = {"design": str(a.design), "design_hash": meta["design_hash"], "controller_source": src, "mode": mode,
           "seed": seed, "split": "validate", "summary": summary, "scenarios": entries}
    if not a.no_plots:
        plt = pyplot()
        fig, axes = plt.subplots(1, 4 if paired else 3, figsize=(16 if paired else 12, 3.8))
        montecarlo.plot_histograms(entries, axes=axes)
        fig.tight_layout()
        buf = io.BytesIO()
        fig.savefig(buf, format="png", dpi=100)
        plt.close(fig)
        atomic_write_bytes(out / "montecarlo.png", buf.getvalue())
    atomic_write_json(out / "montecarlo.json", doc)
    return doc
