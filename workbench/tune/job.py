"""One tuning job: candidates × training scenarios, pick, held-out check, report.

The derivative-free baseline implemented here (the casadi/IPOPT relaxed
optimisation is a separate, optional ``workbench.tune.optimize`` module):

1. candidates: the paper's (e1, e2, t_p) (Sec. 6.1) with Eq. 9's G_m, any
   ``[tuning].starts``, and a Latin hypercube of ``[tuning].candidates``
   points in (log e1, e2/e1, t_p[, log G_m speed]) over ``e1 × e2_ratio ×
   t_p_s[ × G_m_scale]`` (the fourth dimension with ``tune_G_m``:
   :meth:`~workbench.tune.reference_model.ReferenceModelFamily.scaled`; e2 = ratio·e1 with
   ratio in [1.5, 2] by default: the paper's 3.5e-5/2e-5 = 1.75 as a
   start; e1 < e2 and t_p >= min_dwell_s hold by construction);
2. every candidate on every training scenario through the exact simulator,
   as batch tasks ``train/cNNN/sNNNN`` (durable; resumable);
3. optionally, ``optimize.propose_candidates(design, train_results, ...)``
   when that module exists: its proposals are evaluated the same way;
4. finalists: the paper's values and the ``[tuning].finalists`` candidates
   of lowest mean training cost, re-evaluated on ``finalist_train`` further
   training scenarios (default: three times as many; the cost is heavy-tailed);
   best = lowest pooled mean among the finalists with no more pooled runs
   failed or at the cost cap than the paper's (ties go to the paper's
   values); the unconstrained lowest mean is reported beside it;
5. the paper's values and the best candidate on the held-out scenarios
   (``val/<params-hash>/sNNNN``), which tuning never saw.

Optimiser hook
--------------
If ``workbench.tune.optimize`` exists and defines ::

    propose_candidates(design, train_results, *, spec, seed, n_train)
        -> iterable of Candidate or (e1, e2, t_p)

(``train_results``: ``{Candidate: [cost breakdown per training scenario]}``),
its proposals are evaluated on the training scenarios with the exact
simulator like every other candidate and compete in step 4. Proposals that
violate e1 < e2 or t_p >= min_dwell_s are dropped. The proposals (and the
optimiser's per-start record) are stored in the result store under
``optimizer/proposals``, so a rerun of a finished job neither reruns the
optimiser nor recomputes anything.
"""

from __future__ import annotations

import hashlib
import json
import math
import re
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from workbench.errors import DesignError, JobFailed, WorkbenchError

__all__ = ["Candidate", "make_candidates", "filter_admissible", "run_job", "JobFailed", "plot_cost_landscape",
           "plot_time_histories", "tuned_design_text", "worst_case_no_worse", "IMPROVEMENT_TARGET"]

IMPROVEMENT_TARGET = 0.10   # >= 10 % lower mean held-out cost, worst case no worse
PROPOSALS_ID = "optimizer/proposals"   # the optimiser hook's proposals, kept in the store (resume)



@dataclass(frozen=True)
class Candidate:
    """Supervisor parameters (Sec. 6.1: hysteresis e1 < e2, window t_p of Eq. 19)
    and, optionally, the reference model ``G_m`` (Eq. 9) as the parameters of
    :class:`~workbench.tune.reference_model.ReferenceModelFamily` (``gm``;
    None: the design's own G_m)."""

    e1: float
    e2: float
    t_p: float
    origin: str = "lhs"
    gm: tuple | None = None

    def as_dict(self) -> dict:
        d = {"e1": self.e1, "e2": self.e2, "t_p": self.t_p}
        if self.gm is not None:
            d["G_m"] = [float(v) for v in self.gm]
        return d

    @property
    def key(self) -> str:
        v = [round(self.e1, 15), round(self.e2, 15), round(self.t_p, 12)]
        if self.gm is not None:
            v.append([round(float(x), 12) for x in self.gm])
        return hashlib.sha256(json.dumps(v).encode()).hexdigest()[:12]


def make_candidates(design, tspec, seed: int) -> list:
    """Paper's values first, then ``starts``, then a seeded Latin hypercube."""
    sup = design.supervisor
    out = [Candidate(sup.e1, sup.e2, sup.t_p, "paper")]
    out += [Candidate(e1, e2, tp, "start") for e1, e2, tp in tspec.starts]
    n = tspec.candidates
    if n:
        rng = np.random.default_rng(np.random.SeedSequence(int(seed), spawn_key=(2,)))
        u = np.empty((n, 3))
        for j in range(3):
            u[:, j] = (rng.permutation(n) + rng.uniform(size=n)) / n
        le1 = np.log(tspec.e1_range[0]) + u[:, 0] * (np.log(tspec.e1_range[1]) - np.log(tspec.e1_range[0]))
        ratio = tspec.e2_ratio[0] + u[:, 1] * (tspec.e2_ratio[1] - tspec.e2_ratio[0])
        tp = tspec.t_p_range[0] + u[:, 2] * (tspec.t_p_range[1] - tspec.t_p_range[0])
        # windows end on whole steps (Eq. 19 in discrete time): snap t_p to the step grid,
        # never below the minimum dwell time
        h = tspec.step_s
        tp = np.maximum(np.round(tp / h), np.ceil(tspec.min_dwell_s / h - 1e-9)) * h
        gms = [None] * n
        if tspec.tune_G_m:
            # a fourth dimension: G_m's speed (Eq. 9 with its fast poles scaled, log-uniform in
            # G_m_scale; the spec checked the range against the noise limit and the step)
            from workbench.design.reference_model import ReferenceModelFamily

            fam = ReferenceModelFamily.from_tf(design.mrac.G_m)
            u4 = (rng.permutation(n) + rng.uniform(size=n)) / n
            lo, hi = np.log(tspec.G_m_scale)
            gms = [fam.scaled(float(np.exp(lo + v * (hi - lo)))) for v in u4]
        for a, r, t, g in zip(np.exp(le1), ratio, tp, gms):
            out.append(Candidate(float(a), float(a * r), float(t), "lhs", g))
    return out


def filter_admissible(design, tspec, cands: list, log=print, checker=None, keep_first=True):
    """Split ``cands`` by the robustness check of their ``G_m``
    (:class:`~workbench.tune.robust.RobustnessCheck`: stable ``R`` and closed
    loop at the corners and centre of the plant box).

    A candidate without its own ``G_m`` (the design's Eq. 9) is checked once
    with the design's ``G_m``. With ``keep_first`` the first candidate (the
    paper's point, the reference) is kept even if it fails (logged).

    Returns
    -------
    kept : list of Candidate
    rejected : list of dict
        ``Candidate.as_dict()`` plus ``origin`` and ``reason`` per rejected candidate.
    checker : RobustnessCheck
    """
    from workbench.tune.robust import RobustnessCheck

    rc = checker if checker is not None else RobustnessCheck(design, tspec)
    cache, kept, rejected = {}, [], []
    for i, c in enumerate(cands):
        key = None if c.gm is None else tuple(float(v) for v in c.gm)
        if key not in cache:
            cache[key] = rc.check(key)
        res = cache[key]
        if res["admissible"] or (keep_first and i == 0):
            if not res["admissible"]:
                log(f"robustness: the design's own point fails the check ({res['reason']}); kept as the reference")
            kept.append(c)
        else:
            rejected.append(dict(c.as_dict(), origin=c.origin, reason=res["reason"]))
    if rejected:
        log(f"robustness: {len(rejected)} of {len(cands)} candidates rejected before simulation "
            f"(unstable R or closed loop at a plant-box corner/centre)")
    return kept, rejected, rc


def _summ(costs: list, cap: float | None = None) -> dict:
    c = np.asarray(costs, dtype=float)
    out = {"mean_cost": float(np.mean(c)), "worst_cost": float(np.max(c)), "n": int(c.size),
           "median_cost": float(np.median(c)), "p90_cost": float(np.quantile(c, 0.9)),
           "p95_cost": float(np.quantile(c, 0.95))}
    if cap is not None:
        out["n_at_cap"] = int(np.sum(c >= cap * (1 - 1e-12)))   # failed, or capped at failure_cost
    return out


def _components(rows: list, cap: float | None = None) -> dict:
    """Failure counts and the uncapped worst case of a candidate's rows.

    ``failed``: simulator failures (diverged beyond the stroke limit,
    non-finite); ``n_capped``: live runs whose cost reached ``cap`` (vibration
    amplified ~cap-fold: an unstable or limit-cycling episode, not a near
    miss); ``worst_cost_uncapped``: the largest cost of the live runs without
    the cap (None if every run failed)."""
    out = {}
    for k in ("rms_ratio", "bump", "wrong_fraction"):
        v = [r.get(k) for r in rows if r.get(k) is not None]
        out[f"mean_{k}"] = float(np.mean(v)) if v else None
    out["failed"] = int(sum(bool(r.get("failed")) for r in rows))
    live = [r for r in rows if not r.get("failed")]
    unc = [r.get("cost_uncapped", r["cost"]) for r in live]
    unc = [float(u) for u in unc if u is not None]
    out["worst_cost_uncapped"] = float(max(unc)) if unc else None
    if cap is not None:
        out["n_capped"] = int(sum(u >= cap * (1 - 1e-12) for u in unc))
    sw = [int(r.get("n_switches", 0)) for r in rows]
    out["mean_switches"] = float(np.mean(sw)) if sw else 0.0
    out["max_switches"] = int(max(sw)) if sw else 0
    out["max_control_jump_v"] = float(max((r.get("max_control_jump_v") or 0.0) for r in rows)) if rows else 0.0
    out["wrong_time_available"] = bool(rows) and all(r.get("wrong_time_available") for r in rows)
    return out


def worst_case_no_worse(paper: dict, tuned: dict) -> tuple:
    """The worst-case criterion on the held-out set: ``(ok, reason)``.

    The capped ``worst_cost`` alone says nothing once both sets have a run at
    the cap. So "no worse" means all three of: no more simulator failures
    (``failed``), no more runs at the cost cap (``n_at_cap``, failures
    included), and a largest uncapped live-run cost (``worst_cost_uncapped``)
    no larger than the paper's."""
    parts = []
    ok = True
    for k, lab in (("failed", "failed runs"), ("n_at_cap", "runs at the cost cap")):
        good = tuned[k] <= paper[k]
        ok &= good
        parts.append(f"{lab} {paper[k]} -> {tuned[k]}{'' if good else ' (MORE)'}")
    wp, wt = paper.get("worst_cost_uncapped"), tuned.get("worst_cost_uncapped")
    good = wt is not None and (wp is None or wt <= wp * (1 + 1e-12))
    ok &= good
    parts.append(f"worst uncapped live-run cost {wp if wp is None else f'{wp:.4g}'} -> "
                 f"{wt if wt is None else f'{wt:.4g}'}{'' if good else ' (WORSE)'}")
    return bool(ok), "; ".join(parts)


# ---------------------------------------------------------------------------
# tuned design file
# ---------------------------------------------------------------------------
def _fmt(x: float) -> str:
    return repr(float(x))


def _toml_inline(tab: dict) -> str:
    def val(v):
        if isinstance(v, list):
            return "[" + ", ".join(val(x) for x in v) + "]"
        return _fmt(v)

    return "{ " + ", ".join(f"{k} = {val(v)}" for k, v in tab.items()) + " }"


def tuned_design_text(text: str, cand: Candidate, note: str = "", G_m=None) -> str:
    """The design TOML with [supervisor] e1, e2, t_p replaced (comments kept),
    [mrac] G_m replaced by ``G_m`` (a :class:`~workbench.lti.TFSpec`, written
    in the roots form) when given, and any [tuning] section removed, so that
    the file loads with :func:`workbench.design.load` (and hence the
    synthesize/simulate CLIs)."""
    lines = text.splitlines(keepends=True)
    out, section = [], None
    done = set()
    for ln in lines:
        m = re.match(r"\s*\[\s*([A-Za-z0-9_.\-]+)\s*\]\s*(#.*)?$", ln)
        if m:
            section = m.group(1)
            if section == "tuning" or section.startswith("tuning."):
                continue
        if section is not None and (section == "tuning" or section.startswith("tuning.")):
            continue
        if section == "mrac" and G_m is not None:
            km = re.match(r"(\s*)G_m(\s*=\s*)(\{[^\n]*\})(\s*#.*)?(\r?\n)?$", ln)
            if km:
                from workbench.design.reference_model import toml_table

                from workbench.design.reference_model import ReferenceModelFamily

                fam = ReferenceModelFamily.from_tf(G_m)
                note_gm = f"  # tuned G_m: bandwidth (-45 deg) {fam.bandwidth_hz(fam.paper):.3g} Hz, unity DC gain"
                ln = f"{km.group(1)}G_m{km.group(2)}{_toml_inline(toml_table(G_m))}{km.group(4) or note_gm}" \
                     f"{km.group(5) or ''}"
                done.add("G_m")
        if section == "supervisor":
            km = re.match(r"(\s*)(e1|e2|t_p)(\s*=\s*)([^#\n]*?)(\s*#.*)?(\r?\n)?$", ln)
            if km:
                key = km.group(2)
                val = {"e1": cand.e1, "e2": cand.e2, "t_p": cand.t_p}[key]
                comment = km.group(5) or ""
                ln = f"{km.group(1)}{key}{km.group(3)}{_fmt(val)}{comment}{km.group(6) or ''}"
                done.add(key)
        out.append(ln)
    if not {"e1", "e2", "t_p"} <= done:
        raise DesignError("supervisor", f"could not find {sorted({'e1', 'e2', 't_p'} - done)} in the "
                                        f"[supervisor] section to write the tuned design")
    if G_m is not None and "G_m" not in done:
        raise DesignError("mrac.G_m", "could not find a one-line inline table G_m = { ... } in the [mrac] "
                                      "section to write the tuned reference model")
    what = "[supervisor] e1, e2, t_p" + (" and [mrac] G_m (Eq. 9)" if G_m is not None else "")
    head = f"# Tuned by `python -m workbench.tune`: {what} replaced. {note}".rstrip() + "\n"
    return head + "".join(out)


# ---------------------------------------------------------------------------
# plots (take ax=, return handles, never show)
# ---------------------------------------------------------------------------
def plot_cost_landscape(cands: list, mean_costs, *, ax=None, paper=None, best=None, y="e2"):
    """Mean training cost of every evaluated candidate over (e1, e2) or (e1, t_p).

    Parameters
    ----------
    cands : list of Candidate
    mean_costs : array-like
        Mean training cost per candidate.
    ax : matplotlib Axes, optional
    paper, best : Candidate, optional
        Marked with a star / a cross.
    y : {"e2", "t_p"}
        Vertical axis: log10 e2 (marker size ∝ t_p) or t_p (linear).

    Returns
    -------
    dict of artists (``scatter``, ``colorbar``, ``paper``, ``best``, ``contour``).
    """
    import matplotlib.pyplot as plt

    if ax is None:
        _, ax = plt.subplots(figsize=(6, 4.5))
    e1 = np.array([c.e1 for c in cands])
    tp = np.array([c.t_p for c in cands])
    mc = np.asarray(mean_costs, dtype=float)
    if y == "t_p":
        yv, yof, ylab, size = tp, (lambda c: c.t_p), "t_p [s]", 40.0
    else:
        yv = np.log10([c.e2 for c in cands])
        yof, ylab = (lambda c: np.log10(c.e2)), "log10 e2"
        size = 20 + 80 * tp / max(tp.max(), 1e-12)
    h = {}
    if len(cands) >= 6:
        try:
            h["contour"] = ax.tricontourf(np.log10(e1), yv, mc, levels=12, alpha=0.35, cmap="viridis")
        except (ValueError, RuntimeError):
            pass
    h["scatter"] = ax.scatter(np.log10(e1), yv, c=mc, s=size, cmap="viridis", edgecolors="k", linewidths=0.5)
    h["colorbar"] = ax.figure.colorbar(h["scatter"], ax=ax, label="mean training cost")
    if paper is not None:
        h["paper"] = ax.plot(np.log10(paper.e1), yof(paper), "r*", ms=14, label="paper (Sec. 6.1)")[0]
    if best is not None:
        h["best"] = ax.plot(np.log10(best.e1), yof(best), "wX", mec="k", ms=12, label="best (train)")[0]
    ax.set_xlabel("log10 e1")
    ax.set_ylabel(ylab)
    ax.set_title("cost landscape" + (" (marker size ∝ t_p)" if y != "t_p" else ""))
    ax.legend(loc="best", fontsize=8)
    return h


def plot_time_histories(series: dict, *, axes=None):
    """Before/after time histories: σ(t), u(t), isolated acceleration.

    Parameters
    ----------
    series : dict
        ``label -> {"t", "sigma", "u", "accel", "base_accel"}`` (any of the
        last four may be missing).
    axes : sequence of 3 Axes, optional

    Returns
    -------
    dict ``label -> list of Line2D``.
    """
    import matplotlib.pyplot as plt

    if axes is None:
        _, axes = plt.subplots(3, 1, figsize=(8, 7), sharex=True)
    h = {}
    for lab, s in series.items():
        t = np.asarray(s["t"])
        lines = []
        for ax, key in zip(axes, ("sigma", "u", "accel")):
            if s.get(key) is not None:
                lines += ax.plot(t, np.asarray(s[key]), lw=0.8, label=lab)
        h[lab] = lines
    for ax, yl in zip(axes, ("σ (1 = MRAC)", "u [V]", "isolated accel [m/s²]")):
        ax.set_ylabel(yl)
        ax.legend(loc="upper right", fontsize=8)
    axes[-1].set_xlabel("t [s]")
    return h


def _series_of(res) -> dict | None:
    from workbench.tune.objective import _get

    src = [_get(res, "series", "signals", "timeseries") or {}, res]

    def ser(*names):
        for s in src:
            v = _get(s, *names)
            if v is not None:
                return v
        return None

    t = ser("t", "time", "t_s")
    if t is None:
        return None
    return {"t": t, "sigma": ser("sigma", "active", "mode_index"), "u": ser("u", "control", "u_v"),
            "accel": ser("xdd", "accel", "x_ddot", "isolated_accel")}


# ---------------------------------------------------------------------------
# the job
# ---------------------------------------------------------------------------
def _controller_dict(design):
    from workbench import pipeline
    from workbench.artefacts import statespace_to_dict

    try:
        res = pipeline.run(design, riccati=False, analysis=False, validate=False)
    except Exception as exc:  # noqa: BLE001
        raise JobFailed(f"H-infinity synthesis failed: {type(exc).__name__}: {exc}") from exc
    K = res.K_implementable
    if getattr(res, "exit_code", 0) != 0 or K is None:
        raise JobFailed(f"H-infinity synthesis failed: {getattr(res, 'failure', '') or 'no implementable controller'}")
    return statespace_to_dict(K)


def _fn_name(fn) -> str:
    return f"{getattr(fn, '__module__', '?')}.{getattr(fn, '__qualname__', repr(fn))}"


def run_job(design_path, out, *, train=None, validate=None, seed=None, scheduler=None, n_workers=2,
            progress=True, evaluate=None, payload_extra=None, plots=True, chunk=8, log=print,
            relaxed=True) -> dict:
    """Run (or resume) a tuning job and write ``out/tuning_report.json``.

    Parameters
    ----------
    design_path : str or Path
    out : str or Path
        Job directory: result store, report, plots, tuned design.
    train, validate, seed : int, optional
        Override ``[tuning]`` sizes and seed.
    scheduler, n_workers, progress
        Passed to :func:`workbench.tune.batch.run_tasks`.
    evaluate : callable, optional
        Task function (default :func:`workbench.tune.evaluate.evaluate_task`,
        the exact simulator); inject a stand-in for tests.
    payload_extra : dict, optional
        Extra keys merged into every payload (e.g. ``sleep_s`` for the stand-in).
    plots : bool
        Write the PNG plots.
    relaxed : bool
        Run the casadi/IPOPT relaxed optimiser (``workbench.tune.optimize``)
        on top of the Latin-hypercube candidates (default True; minutes).
    chunk : int
        Scenarios of one candidate simulated side by side in one batch task
        (``simulate_batch``); results are still stored one row per
        (candidate, scenario), so the chunk size does not affect resume.

    Returns
    -------
    dict
        The report (also written atomically to ``out/tuning_report.json``).

    Raises
    ------
    DesignError, StoreMismatch, SchedulerUnreachable
        Bad input, before any work.
    JobFailed, BatchError
        Failures during the job (finished tasks stay in the store).
    """
    from workbench.design.model import design_hash
    from workbench.artefacts import atomic_write_json, atomic_write_text
    from workbench.tune.batch import Session, run_tasks
    from workbench.tune.evaluate import code_hash, evaluate_task
    from workbench.design.tuning import load, spec_hash
    from workbench.tune.store import ResultStore

    t0 = time.perf_counter()
    design_path = str(Path(design_path).resolve())
    design, tspec = load(design_path)
    n_train = tspec.train if train is None else int(train)
    n_val = tspec.validate if validate is None else int(validate)
    job_seed = tspec.seed if seed is None else int(seed)
    for name, v in (("--train", n_train), ("--validate", n_val)):
        if v < 1:
            raise DesignError(name, f"expected a positive number of scenarios, got {v}")
    if job_seed < 0:
        raise DesignError("--seed", f"expected a non-negative seed, got {job_seed}")
    evaluate = evaluate or evaluate_task
    cands = make_candidates(design, tspec, job_seed)
    dh = design_hash(design)
    session = Session(scheduler, n_workers=n_workers).open()   # an unreachable scheduler fails here
    try:
        # robustness filter before any simulation (workbench.tune.robust): a G_m whose RST
        # denominator R is unstable (or closed loop with exact estimates unstable) at a corner or
        # the centre of the plant box is not simulated; the paper's point is always kept (reference)
        cands, rejected, robust = filter_admissible(design, tspec, cands, log)
        rejected = [dict(r, stage="before simulation") for r in rejected]
        real = evaluate is evaluate_task
        controller = _controller_dict(design) if real else None
    except BaseException:
        session.close()
        raise
    k_hash = hashlib.sha256(json.dumps(controller, sort_keys=True).encode()).hexdigest()[:16]
    c_hash = code_hash() if real else None
    meta = {"design_hash": dh, "tuning_hash": spec_hash(tspec), "seed": job_seed, "train": n_train,
            "validate": n_val, "evaluator": _fn_name(evaluate), "controller_hash": k_hash, "simulator_code_hash": c_hash,
            "candidates": hashlib.sha256(json.dumps([c.as_dict() for c in cands]).encode()).hexdigest()[:12],
            "payload_extra": payload_extra or {}}
    out = Path(out)
    try:
        store = ResultStore(out, meta)
    except BaseException:
        session.close()
        raise
    # Workers read a snapshot of the design inside the job directory, so that
    # edits to the original file during a run cannot mix two designs (the
    # store's design hash already refuses a changed file on resume).
    snapshot = out / "design_snapshot.toml"
    src_text = Path(design_path).read_text(encoding="utf-8")
    if not snapshot.exists() or snapshot.read_text(encoding="utf-8") != src_text:
        atomic_write_text(snapshot, src_text)
    load_snapshot = load(snapshot)
    if design_hash(load_snapshot[0]) != dh:
        store.close()
        session.close()
        raise JobFailed(f"design file {design_path} changed while the job was starting; rerun")
    try:
        base = {"design_path": str(snapshot.resolve()), "design_hash": dh, "job_seed": job_seed,
                "controller": controller, "code_hash": c_hash, **(payload_extra or {})}

        chunk_ = max(int(chunk), 1)

        def group_tasks(c, prefix, split, n, start=0):
            """(tuple of ids, payload) per chunk of scenarios start..start+n-1 of candidate c."""
            out_ = []
            for a in range(start, start + n, chunk_):
                idx = list(range(a, min(a + chunk_, start + n)))
                out_.append((tuple(f"{prefix}/s{i:04d}" for i in idx),
                             dict(base, candidate=c.as_dict(), split=split, indices=idx)))
            return out_

        computed, total = 0, 0
        kw = dict(session=session, progress=progress)   # one set of workers for every phase
        # -- training grid -------------------------------------------------------
        ids = {(ci, i): f"train/c{ci:03d}/s{i:04d}" for ci in range(len(cands)) for i in range(n_train)}
        tasks = [t for ci, c in enumerate(cands) for t in group_tasks(c, f"train/c{ci:03d}", "train", n_train)]
        r = run_tasks(tasks, evaluate, store, desc="train", **kw)
        computed += r.computed
        total += len(ids)
        train_rows = {ci: [r.results[ids[(ci, i)]] for i in range(n_train)] for ci in range(len(cands))}

        # -- optional optimiser hook -------------------------------------------
        optimizer_used = None
        optimizer_note = "not requested" if not relaxed else "module not available"
        optimize = None
        if relaxed:
            try:
                from workbench.tune import optimize  # noqa: F401  (optional)
            except ImportError:
                optimize = None
        optimizer_starts = None
        if optimize is not None and hasattr(optimize, "propose_candidates"):
            cached = store.get(PROPOSALS_ID)
            if cached is not None:       # a rerun: the optimiser's proposals are durable like the tasks
                props = [Candidate(d["e1"], d["e2"], d["t_p"], d.get("origin", "optimize"),
                                   tuple(d["G_m"]) if d.get("G_m") is not None else None)
                         for d in cached["candidates"]]
                run_status, optimizer_starts = cached["status"], cached.get("starts")
            else:
                props = optimize.propose_candidates(design, {c: train_rows[i] for i, c in enumerate(cands)},
                                                    spec=tspec, seed=job_seed, n_train=n_train)
                props = [p if isinstance(p, Candidate) else
                         Candidate(float(p[0]), float(p[1]), float(p[2]), "optimize") for p in props or ()]
                last = getattr(optimize, "LAST_RUN", {})
                run_status = str(last.get("status", "no candidates"))
                optimizer_starts = [{k: r.get(k) for k in ("start", "q", "status", "iterations", "wall_s",
                                                           "exact_start", "exact_best", "dropped", "robust_rejected")}
                                    for r in last.get("starts", [])] or None
                store.put(PROPOSALS_ID, {"candidates": [dict(c.as_dict(), origin=c.origin) for c in props],
                                         "status": run_status, "starts": optimizer_starts})
            extra, seen = [], {c.key for c in cands}
            props, rej_opt, _ = filter_admissible(design, tspec, props, log, checker=robust, keep_first=False)
            rejected += [dict(r, stage="optimizer proposal") for r in rej_opt]
            for pc in props:
                if not (pc.e1 < pc.e2 and pc.t_p >= tspec.min_dwell_s) or pc.key in seen:
                    continue
                seen.add(pc.key)
                extra.append(pc)
            tasks = [t for pc in extra for t in group_tasks(pc, f"train/x{pc.key}", "train", n_train)]
            if tasks:
                r = run_tasks(tasks, evaluate, store, desc="train (optimizer)", **kw)
                computed += r.computed
                total += len(extra) * n_train
                for pc in extra:
                    cands.append(pc)
                    train_rows[len(cands) - 1] = [r.results[f"train/x{pc.key}/s{i:04d}"] for i in range(n_train)]
            if props:
                optimizer_used = f"{_fn_name(optimize.propose_candidates)} ({run_status})"
            else:
                optimizer_note = run_status if run_status.startswith("skipped") else f"skipped: {run_status}"

        train_mean = np.array([np.mean([x["cost"] for x in train_rows[i]]) for i in range(len(cands))])
        train_worst = np.array([np.max([x["cost"] for x in train_rows[i]]) for i in range(len(cands))])
        cap = tspec.failure_cost * (1 - 1e-12)
        train_ncap = np.array([sum(x["cost"] >= cap for x in train_rows[i]) for i in range(len(cands))])
        # -- finalists on a second training batch ------------------------------
        # the cost is heavy-tailed (a run at the cap moves a 32-scenario mean by 0.6), so the
        # best few candidates and the paper's are re-evaluated on further training scenarios
        # (indices n_train.., still disjoint from the held-out stream) and selected on the pool
        n_extra = 3 * n_train if tspec.finalist_train is None else int(tspec.finalist_train)
        order = [int(i) for i in np.argsort(train_mean, kind="stable") if i != 0][:tspec.finalists]
        pooled = {i: list(train_rows[i]) for i in range(len(cands))}
        if order and n_extra:
            finalists = [0] + order
            tasks = [t for i in finalists
                     for t in group_tasks(cands[i], f"train2/{cands[i].key}", "train", n_extra, start=n_train)]
            r = run_tasks(tasks, evaluate, store, desc="train (finalists)", **kw)
            computed += r.computed
            total += len(finalists) * n_extra
            for i in finalists:
                pooled[i] += [r.results[f"train2/{cands[i].key}/s{j:04d}"] for j in range(n_train, n_train + n_extra)]
        else:
            finalists = list(range(len(cands)))
        sel_mean = {i: float(np.mean([x["cost"] for x in pooled[i]])) for i in finalists}
        sel_ncap = {i: int(sum(x["cost"] >= cap for x in pooled[i])) for i in finalists}
        # lowest pooled mean among the finalists with no more runs failed or at the cost cap than
        # the paper's (the capped worst case is the cap for both as soon as one run fails);
        # the paper comes first and only a strictly lower mean replaces it
        best_i = 0
        for i in finalists:
            if sel_ncap[i] <= sel_ncap[0] and sel_mean[i] < sel_mean[best_i]:
                best_i = i
        best_unconstrained_i = int(np.argmin(train_mean))
        # final numeric re-check of the selected point (numpy roots over the plant box): every
        # candidate passed the filter, so this only trips on a bug; it falls back to the best
        # admissible finalist (else the paper's point) rather than report an inadmissible G_m
        final_check = robust.check(cands[best_i].gm) if cands[best_i].gm is not None else None
        if final_check is not None and not final_check["admissible"]:
            log(f"robustness: the selected point fails the re-check ({final_check['reason']}); falling back")
            ok_f = [i for i in finalists if cands[i].gm is None or robust.check(cands[i].gm)["admissible"]]
            best_i = min(ok_f, key=lambda i: (sel_ncap[i] > sel_ncap[0], sel_mean[i])) if ok_f else 0
        paper, best = cands[0], cands[best_i]

        # -- held-out ----------------------------------------------------------
        which = [paper] if best_i == 0 else [paper, best]
        tasks = [t for c in which for t in group_tasks(c, f"val/{c.key}", "validate", n_val)]
        r = run_tasks(tasks, evaluate, store, desc="held-out", **kw)
        computed += r.computed
        total += len(which) * n_val
        val = {c.key: [r.results[f"val/{c.key}/s{i:04d}"] for i in range(n_val)] for c in which}
    finally:
        store.close()
        session.close()

    from workbench.design.reference_model import ReferenceModelFamily

    fam = ReferenceModelFamily.from_tf(design.mrac.G_m)
    noise_hz = float(design.mrac.noise_limit_hz)

    def reference_model(c):
        if c.gm is None:
            return dict(fam.describe(tf=design.mrac.G_m, noise_limit_hz=noise_hz), tuned=False,
                        source="[mrac].G_m (Eq. 9, as written in the design file)",
                        G_m_as_written=design.raw.get("mrac", {}).get("G_m"))
        return dict(fam.describe(p=c.gm, noise_limit_hz=noise_hz), tuned=True,
                    source="tuned (workbench.tune.reference_model: the design's zeros, unity DC gain)")

    def entry(c, ci):
        rows = val[c.key]
        s = _summ([x["cost"] for x in rows], tspec.failure_cost)
        return {"mean_cost": s["mean_cost"], "worst_cost": s["worst_cost"], "median_cost": s["median_cost"],
                "p90_cost": s["p90_cost"], "p95_cost": s["p95_cost"], "n_at_cap": s["n_at_cap"], "e1": c.e1,
                "e2": c.e2, "t_p": c.t_p, "reference_model": reference_model(c),
                "origin": c.origin, "train_mean_cost": float(train_mean[ci]),
                "train_worst_cost": float(train_worst[ci]), "train_n_at_cap": int(train_ncap[ci]),
                "selection_mean_cost": sel_mean.get(ci), "selection_n_at_cap": sel_ncap.get(ci),
                "selection_scenarios": len(pooled[ci]),
                **_components(rows, tspec.failure_cost)}

    rep_paper, rep_tuned = entry(paper, 0), entry(best, best_i)
    improvement = (rep_paper["mean_cost"] - rep_tuned["mean_cost"]) / rep_paper["mean_cost"] \
        if rep_paper["mean_cost"] > 0 else 0.0
    worst_ok, worst_why = worst_case_no_worse(rep_paper, rep_tuned)
    # how sure: paired bootstrap over the held-out scenarios (the same scenario for both)
    cp = np.array([x["cost"] for x in val[paper.key]])
    ct = np.array([x["cost"] for x in val[best.key]])
    rs = np.random.default_rng(np.random.SeedSequence(job_seed, spawn_key=(7,)))
    idx = rs.integers(0, n_val, size=(2000, n_val))
    boot = 1.0 - ct[idx].mean(axis=1) / np.maximum(cp[idx].mean(axis=1), 1e-300)
    paired = {"improvement_ci95": [float(np.quantile(boot, 0.025)), float(np.quantile(boot, 0.975))],
              "tuned_better": int(np.sum(ct < cp - 1e-12)), "tuned_worse": int(np.sum(ct > cp + 1e-12)),
              "method": "paired bootstrap over the held-out scenarios, 2000 resamples"}
    met = improvement >= IMPROVEMENT_TARGET and worst_ok
    cap_note = (f"; improvement 95 % interval [{100 * paired['improvement_ci95'][0]:.1f}, "
                f"{100 * paired['improvement_ci95'][1]:.1f}] % (paired bootstrap; tuned better on "
                f"{paired['tuned_better']}, worse on {paired['tuned_worse']} of {n_val})"
                f"; worst case: {worst_why} (of {n_val}; capped worst cost {rep_paper['worst_cost']:.4g} -> "
                f"{rep_tuned['worst_cost']:.4g}, 95th percentile {rep_paper['p95_cost']:.4g} -> "
                f"{rep_tuned['p95_cost']:.4g}, median {rep_paper['median_cost']:.4g} -> "
                f"{rep_tuned['median_cost']:.4g})")
    # evidence on the paper's near-optimality: its rank among candidates on training data
    rank = int(np.sum(train_mean < train_mean[0]))
    if best_i == 0:
        verdict = (f"tuning did not help: the paper's values (Sec. 6.1) had the lowest mean training "
                   f"cost of all {len(cands)} candidates, so they are kept; held-out mean cost "
                   f"{rep_paper['mean_cost']:.4g}")
    elif met:
        verdict = (f"tuning helped: held-out mean cost {rep_paper['mean_cost']:.4g} -> "
                   f"{rep_tuned['mean_cost']:.4g} ({100 * improvement:.1f} % lower, target >= "
                   f"{100 * IMPROVEMENT_TARGET:.0f} %), worst case no worse")
    else:
        verdict = (f"tuning did not meet the target: held-out mean cost {rep_paper['mean_cost']:.4g} -> "
                   f"{rep_tuned['mean_cost']:.4g} ({100 * improvement:.1f} % lower; target >= "
                   f"{100 * IMPROVEMENT_TARGET:.0f} %), worst case {'no worse' if worst_ok else 'WORSE'}; "
                   f"the paper ranked {rank + 1} of {len(cands)} candidates on training cost")
    report = {
        "paper": rep_paper, "tuned": rep_tuned, "improvement": float(improvement), "held_out_paired": paired,
        "target": {"min_improvement": IMPROVEMENT_TARGET, "worst_case_no_worse": True, "met": bool(met),
                   "worst_case_ok": bool(worst_ok), "worst_case": worst_why,
                   "worst_case_definition": "no more failed runs, no more runs at the cost cap, and a largest "
                                            "uncapped live-run cost no larger than the paper's (held-out)"},
        "verdict": verdict + cap_note,
        "paper_training_rank": rank + 1,
        "selection": (f"the paper's values and the {len(finalists) - 1} candidates of lowest mean training cost "
                      f"({n_train} scenarios) re-evaluated on {n_extra if len(finalists) < len(cands) else 0} "
                      f"further training scenarios; the lowest pooled mean among those with no more pooled runs "
                      f"failed or at the cost cap than the paper's"),
        "finalists": [dict(cands[i].as_dict(), origin=cands[i].origin, selection_mean_cost=sel_mean[i],
                           selection_n_at_cap=sel_ncap[i], selection_scenarios=len(pooled[i])) for i in finalists],
        "best_unconstrained_train": dict(cands[best_unconstrained_i].as_dict(),
                                         train_mean_cost=float(train_mean[best_unconstrained_i]),
                                         train_worst_cost=float(train_worst[best_unconstrained_i])),
        "robustness": {
            "definition": "a G_m is admissible iff, at the 8 corners and the centre of the [tuning] a1 x a2 x b "
                          "box, the RST denominator R (Diophantine solve of workbench.sim.mrac) has every "
                          f"root at Re s <= -{robust.sigma:g} rad/s and the closed loop A R + B S with exact "
                          "estimates is stable (workbench/tune/robust.py); Latin-hypercube candidates and "
                          "optimizer proposals failing it are not simulated",
            "sigma_rad_s": robust.sigma, "points": robust.theta.tolist(),
            "n_rejected": len(rejected), "rejected": rejected,
            "paper": robust.check(None), "tuned": robust.check(best.gm),
            "tuned_fallback": bool(final_check is not None and not final_check["admissible"])},
        "tasks_total": int(total), "tasks_computed_this_run": int(computed),
        "design_file": design_path, "design_hash": dh, "seed": job_seed, "train": n_train,
        "validate": n_val, "evaluator": meta["evaluator"],
        "optimizer_starts": optimizer_starts,
        "optimizer": optimizer_used or ("none (derivative-free Latin-hypercube baseline; casadi/IPOPT "
                                        f"relaxed optimisation {optimizer_note})"),
        "objective": {"bump_weight": tspec.bump_weight, "wrong_controller_weight": tspec.wrong_controller_weight,
                      "failure_cost": tspec.failure_cost, "convergence_tol": tspec.convergence_tol,
                      "definition": "rms_ratio + bump_weight * sum|du|/u_sat + wrong_controller_weight * "
                                    "T_wrong/T (see workbench/tune/objective.py)"},
        "candidates": [dict(c.as_dict(), origin=c.origin, train_mean_cost=float(train_mean[i]),
                            train_worst_cost=float(train_worst[i]), train_n_at_cap=int(train_ncap[i]))
                       for i, c in enumerate(cands)],
        "artefacts": {},
    }
    # -- artefacts -----------------------------------------------------------
    tuned_path = out / "tuned_design.toml"
    text = src_text
    atomic_write_text(tuned_path, tuned_design_text(
        text, best, note=f"Job seed {job_seed}, {n_train} training scenarios; see tuning_report.json.",
        G_m=fam.tf(best.gm) if best.gm is not None else None))
    report["artefacts"]["tuned_design"] = str(tuned_path)
    if plots:
        report["artefacts"].update(_plots(out, cands, train_mean, paper, best, which, n_val, val,
                                          base if evaluate is evaluate_task else None, log))
    report["elapsed_s"] = time.perf_counter() - t0
    atomic_write_json(out / "tuning_report.json", report)
    return report


def _plots(out, cands, train_mean, paper, best, which, n_val, val, base, log) -> dict:
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    from workbench.artefacts import atomic_savefig

    arts = {}
    fig, axs = plt.subplots(1, 2, figsize=(12, 4.8))
    plot_cost_landscape(cands, train_mean, ax=axs[0], paper=paper, best=best, y="e2")
    plot_cost_landscape(cands, train_mean, ax=axs[1], paper=paper, best=best, y="t_p")
    fig.tight_layout()
    arts["cost_landscape"] = str(atomic_savefig(fig, out / "cost_landscape.png", dpi=110))
    plt.close(fig)
    if base is None:
        return arts
    # before/after on the held-out scenario where the two differ most
    if len(which) == 2:
        d = [val[best.key][i]["cost"] - val[paper.key][i]["cost"] for i in range(n_val)]
        idx = int(np.argmin(d))
    else:
        idx = 0
    try:
        from workbench.tune.evaluate import simulate_candidate

        series = {}
        for lab, c in (("paper", paper), ("tuned", best)):
            res, _, _ = simulate_candidate(dict(base, candidate=c.as_dict(), split="validate", indices=[idx]))
            s = _series_of(res[0])
            if s is not None:
                series[lab] = s
        if series:
            fig, axes = plt.subplots(3, 1, figsize=(8, 7), sharex=True)
            plot_time_histories(series, axes=axes)
            axes[0].set_title(f"held-out scenario validate-{idx:04d}: paper vs tuned")
            fig.tight_layout()
            arts["time_histories"] = str(atomic_savefig(fig, out / "time_histories.png", dpi=110))
            plt.close(fig)
    except Exception as exc:  # noqa: BLE001 - a plot must not fail the job
        log(f"warning: time-history plot skipped: {type(exc).__name__}: {exc}")
    return arts
