"""The hybrid on an independent scenario distribution: every run set against H-inf alone on the
same scenario (paired), for the four loops of the tuning report and the supervisor options of
``[supervisor] hinf_guard`` / ``engage_gate``.

usage (from the repository root):
    python benchmarks/bench_hybrid_independent.py [N] [SEED]

N scenarios (default 102) drawn from this file's own distribution (not the project's
generators in workbench/tune/scenarios.py; seed default 2026):

* base acceleration: band-limited random noise in one of 0.5-3, 1-6, 3-12, 8-25, 0.5-30 Hz,
  or a sine at 2, 5, 10 or 20 Hz; RMS uniform in 0.5-1.5 m/s^2;
* 12 % of the scenarios run a truth plant beyond the model (sim/truth.py: a 0.3-1.0 ms
  Pade(3) delay, a 80-200 Hz servo valve, a 60-150 Hz structural mode);
* initial estimates: each of a1, a2, b off by a uniform 0-30 % with a random sign;
* 0, 1 or 2 plant jumps at uniform times in [1 s, T - 2 s], each parameter within +-40 % of
  the nominal;
* duration 15, 20, 25 or 30 s (truth-plant scenarios 20 s: one batch structure); the RMS
  ratio is taken from 2 s to the end (transients count).

Loops (designs/zhang2005.toml's controller K in every one):
  hinf          H-inf alone (mode "hinf")
  mrac          MRAC alone (mode "mrac") with the tuned design's G_m
  paper before  benchmarks/cases/zhang2005_recommended_before_retune.toml: the paper's e1, e2, t_p, G_m
                with the supervisor options as shipped before abort_predicted, guard_reset, relock_move
                (hinf_guard, engage_gate, engage_check, abort_margin)
  tuned before  benchmarks/cases/zhang2005_tuned_before_retune.toml: the tuned design as shipped before
                (e1, e2, t_p, G_m of a tuning in which transients did not count)
  paper         designs/zhang2005_recommended.toml as it is (the paper's thresholds with today's options:
                the above and abort_predicted, guard_reset, relock_move)
  tuned         designs/zhang2005_tuned.toml as it is (re-tuned with transients counted, today's options; since
                the observer hand-back, the G_m zeros -1.2 / -130 rad/s and engage_stroke = 0.4; since the held-out
                analysis perf_margin 1.15, relock_move 0.02, rst_max_step 0.0175; since then guard_zeros, guard_relock)
  tuned before observer
                benchmarks/cases/zhang2005_tuned_before_observer.toml: the tuned design as shipped before those three
  tuned before held-out
                benchmarks/cases/zhang2005_tuned_before_heldout.toml: the tuned design as shipped before the analysis
                of the held-out set's worst runs (docs/heldout_worst.md: perf_margin 1.1, relock_move 0.05,
                rst_max_step 0.02; since then 1.15, 0.02, 0.0175)
  paper options before / tuned options before
                benchmarks/cases/zhang2005_{recommended,tuned}_before_guard_both.toml: the two designs as
                shipped before abort_since_jump and guard_data_s (paired against "paper" / "tuned")
  tuned G_m zeros
                benchmarks/cases/zhang2005_tuned_gm_zeros.toml: the tuned design with its G_m zeros at
                -1.2, -130 rad/s (chosen by benchmarks/bench_gm_zeros.py; the tuned design's are -1.6, -100),
                the same poles; a candidate, paired against "tuned"
  tuned observer / tuned G_m zeros observer
                benchmarks/cases/zhang2005_tuned_observer.toml, benchmarks/cases/zhang2005_tuned_gm_zeros_observer.toml:
                the two with [bumpless] handback = "observer" (the MRAC -> H-inf hand-back of
                workbench/sim/bumpless.py); candidates, paired against "tuned"
  tuned G_m zeros stroke
                benchmarks/cases/zhang2005_tuned_gm_zeros_stroke.toml: the G_m-zeros candidate with
                [supervisor] engage_stroke = 0.4 (workbench/sim/engage.py); paired against "tuned"
  tuned G_m zeros stroke observer
                benchmarks/cases/zhang2005_tuned_gm_zeros_stroke_observer.toml: the same with the observer
                hand-back too; paired against "tuned"
  tuned before guard zeros
                benchmarks/cases/zhang2005_tuned_before_guard_zeros.toml: the tuned design as shipped before
                [supervisor] guard_zeros = [-1.6, -100] (an engagement out of a degraded H-inf tracks G_m with
                the paper's zeros) and guard_relock; "tuned" paired against it
  tuned graded  the tuned design with guard_graded too (the guard's settle time graded by H-inf's measured
                degradation; not shipped), paired against "tuned"

The four-loop table (the report's first): H-inf alone, MRAC alone, the paper's thresholds (the
recommended design) and the tuned design, before (as shipped before the observer hand-back, and before
the held-out analysis) and after (designs/zhang2005_tuned.toml as it is), in the columns below.

Columns: geometric mean of rms_ratio / rms_ratio(H-inf alone) with a paired-bootstrap 95 %
interval (2000 resamples of the scenarios), below / above 8 Hz (dominant frequency: the
sine's, the band's geometric centre), the worst ratio, runs above 1.02 x H-inf alone, runs
with an absolute RMS ratio > 1 (amplifying) and how many of those H-inf alone amplifies
too, divergences (a diverged run enters the means at 20, the tuning's failure cost), the
largest stroke, and, on the scenarios where H-inf alone amplifies (> 1.2), the loop's
ratios. Switch transients: for every switch of a loop, the energy of the payload acceleration
(sum of x''^2) over the 0.5 s after it, divided by H-inf alone's over the same 0.5 s of the same
scenario, per direction (H-inf -> MRAC, MRAC -> H-inf): geometric mean and largest.
"""
import math
import os
import sys
import time
from dataclasses import replace

import numpy as np

from workbench import sim
from workbench.design.model import load
from workbench.design.scenarios import DisturbanceSpec, JumpSpec, TruthComponent, TruthSpec
from workbench.tune.controller import controller_dict
from workbench.tune.objective import post_jump_ratio
from workbench.artefacts import statespace_from_dict

# the report's closing lines as the held-out benchmark writes them (this script runs from benchmarks/,
# on sys.path[0])
from bench_tuned_heldout import write_report  # noqa: E402

N = int(sys.argv[1]) if len(sys.argv) > 1 else 102
SEED = int(sys.argv[2]) if len(sys.argv) > 2 else 2026
FAIL = 20.0
BANDS = ((0.5, 3.0), (1.0, 6.0), (3.0, 12.0), (8.0, 25.0), (0.5, 30.0))
SINES = (2.0, 5.0, 10.0, 20.0)


def draw(rng, nominal, env, i):
    kind = rng.uniform()
    rms = float(rng.uniform(0.5, 1.5))
    if kind < 0.6:
        band = BANDS[int(rng.integers(len(BANDS)))]
        dist = DisturbanceSpec(kind="random", band_hz=band, rms_m_s2=rms, seed=int(rng.integers(2 ** 31 - 1)))
        f_dom = math.sqrt(band[0] * band[1])
    else:
        f = SINES[int(rng.integers(len(SINES)))]
        dist = DisturbanceSpec(kind="sine", frequency_hz=(f,), amplitude_m_s2=(rms * math.sqrt(2.0),), rms_m_s2=rms)
        f_dom = f
    truth = None
    if rng.uniform() < 0.12:
        k = int(rng.integers(3))
        if k == 0:
            c = TruthComponent(kind="delay", delay_s=float(rng.uniform(0.3e-3, 1.0e-3)), pade_order=3)
        elif k == 1:
            c = TruthComponent(kind="valve", bandwidth_hz=float(rng.uniform(80.0, 200.0)), damping=0.7)
        else:
            c = TruthComponent(kind="mode", frequency_hz=float(rng.uniform(60.0, 150.0)), damping=0.05,
                               gain=float(rng.uniform(0.05, 0.2)))
        truth = TruthSpec(components=(c,), name=f"ind-{i}")
    T = 20.0 if truth is not None else float(rng.choice([15.0, 20.0, 25.0, 30.0]))
    nj = int(rng.integers(3))
    times = np.sort(rng.uniform(1.0, T - 2.0, size=nj))
    jumps = tuple(JumpSpec(float(t), *(float(x) for x in nominal * rng.uniform(0.6, 1.4, size=3))) for t in times)
    theta0 = tuple(float(x) for x in nominal * (1.0 + rng.uniform(0.0, 0.3, size=3) * rng.choice([-1.0, 1.0], size=3)))
    sc = sim.Scenario(duration_s=T, step_s=5e-4, disturbance=dist, jumps=jumps, theta0=theta0, environment=env,
                      truth=truth, metric_window_s=(2.0, T), noise_seed=int(rng.integers(2 ** 31 - 1)),
                      name=f"ind-{i:03d}")
    return sc, f_dom


def with_options(design, **opts):
    return replace(design, supervisor=replace(design.supervisor, **opts))


# the four-loop table: (row label, loop name, design file)
FOUR_LOOPS = (("H-inf alone", "hinf", "`designs/zhang2005_tuned.toml`, mode hinf"),
              ("MRAC alone", "mrac", "`designs/zhang2005_tuned.toml`, mode mrac"),
              ("paper's thresholds", "paper", "`designs/zhang2005_recommended.toml`"),
              ("tuned, before the observer hand-back", "tuned before observer",
               "`benchmarks/cases/zhang2005_tuned_before_observer.toml`"),
              ("tuned, before the held-out analysis", "tuned before held-out",
               "`benchmarks/cases/zhang2005_tuned_before_heldout.toml`"),
              ("tuned, before the guard options", "tuned before guard zeros",
               "`benchmarks/cases/zhang2005_tuned_before_guard_zeros.toml`"),
              ("tuned (shipped)", "tuned", "`designs/zhang2005_tuned.toml`"))
TRANSIENT_S = 0.5     # the window after a switch whose x'' energy is set against H-inf alone's


def switch_transients(r, ref_xdd):
    """``(to_mrac, to_hinf)``: per switch of run ``r``, its x'' energy over TRANSIENT_S after the switch
    divided by H-inf alone's (``ref_xdd``, same scenario) over the same samples."""
    h = r.t[1] - r.t[0]
    n = int(round(TRANSIENT_S / h))
    out = ([], [])
    for t in r.metrics["switch_times_s"]:
        k = min(int(round(t / h)), r.t.size - 1)
        seg = slice(k, min(k + n, r.t.size))
        ref = float(np.sum(ref_xdd[seg] ** 2))
        if ref > 0 and np.all(np.isfinite(r.xdd[seg])):
            out[0 if r.series["sigma"][k] > 0.5 else 1].append(float(np.sum(r.xdd[seg] ** 2)) / ref)
    return out


def run_loop(design, scs, K, mode, ref=None):
    """Runs grouped by (duration, truth plant or not): a batch needs equal durations. ``ref``: H-inf
    alone's x'' per scenario (the switch transients' reference); with ``ref=None`` each entry keeps
    its own x'' (for H-inf alone's run)."""
    out = [None] * len(scs)
    groups = {}
    for i, sc in enumerate(scs):
        groups.setdefault((sc.duration_s, sc.truth is not None), []).append(i)
    for idx in groups.values():
        rs = sim.simulate_batch(design, [scs[i] for i in idx], controller=K, mode=mode, backend="auto")
        for i, r in zip(idx, rs):
            ok = r.status == "ok" and math.isfinite(r.metrics["rms_ratio"])
            xr = r.series["x_r"]
            pj = post_jump_ratio(r.t, r.xdd, r.zdd, [j.time_s for j in scs[i].jumps]) if ok else None
            out[i] = {"ok": ok, "rms": r.metrics["rms_ratio"] if ok else math.nan,
                      "pj": math.nan if pj is None else pj,
                      "stroke": float(np.nanmax(np.abs(xr))) if np.isfinite(xr).any() else math.nan,
                      "switches": len(r.metrics["switch_times_s"]),
                      "transients": switch_transients(r, ref[i]) if ref is not None else ([], []),
                      **({"xdd": r.xdd.copy()} if ref is None else {})}
    return out


DELAY_JUMPS = ((0.6, 0.6, 1.4), (1.0, 0.6, 1.4), (1.4, 0.6, 1.4), (0.6, 0.6, 1.0), (1.0, 0.6, 1.0), (1.4, 0.6, 1.0),
               (1.4, 0.6, 0.6))


def delay_reproducer(K, loops, env, nominal):
    """The guard's case: a 0.78 ms Pade(3) delay as truth plant, a 20 Hz sine of 1 m/s^2, and at
    3 s a jump to the plants of DELAY_JUMPS (x nominal), on which H-inf alone amplifies; 15 s, the
    RMS ratio from 2 s (and from 6 s: after the transient)."""
    tr = TruthSpec(components=(TruthComponent(kind="delay", delay_s=0.78e-3, pade_order=3),), name="delay")
    scs = [sim.Scenario(duration_s=15.0, step_s=5e-4, environment=env, truth=tr, metric_window_s=(2.0, 15.0),
                        disturbance=DisturbanceSpec(kind="sine", frequency_hz=(20.0,), amplitude_m_s2=(1.0,)),
                        jumps=(JumpSpec(3.0, *(float(x) for x in nominal * np.array(f))),)) for f in DELAY_JUMPS]
    names = [n for n in loops if n != "mrac"]
    out = ["\nThe guard's case (0.78 ms delay truth plant, 20 Hz sine, a jump at 3 s to the plant x nominal; "
           "absolute RMS ratio from 2 s / from 6 s):\n",
           "| jump to (a1, a2, b) x nominal | " + " | ".join(names) + " |", "| --- |" + " --- |" * len(names)]
    res = {}
    for n in names:
        d, mode = loops[n]
        res[n] = sim.simulate_batch(d, scs, controller=K, mode=mode, backend="auto")
    for i, f in enumerate(DELAY_JUMPS):
        cells = []
        for n in names:
            r = res[n][i]
            late = r.t >= 6.0
            lr = float(np.sqrt(np.mean(r.xdd[late] ** 2) / np.mean(r.zdd[late] ** 2)))
            cells.append(f"{r.metrics['rms_ratio']:.3f} / {lr:.3f}" if r.ok else "diverged")
        out.append(f"| {f} | " + " | ".join(cells) + " |")
    return out


def boot(logr, rng, n=2000):
    idx = rng.integers(0, logr.size, size=(n, logr.size))
    m = logr[idx].mean(axis=1)
    return math.exp(logr.mean()), math.exp(np.percentile(m, 2.5)), math.exp(np.percentile(m, 97.5))


def main():
    t_cpu, t_wall = time.process_time(), time.perf_counter()
    load_before = os.getloadavg()
    base = load("designs/zhang2005.toml")
    K = statespace_from_dict(controller_dict(base))
    rec = load("designs/zhang2005_recommended.toml")
    tuned = load("designs/zhang2005_tuned.toml")
    env = tuned.extra.get("environment")
    nominal = np.array(tuned.plant.theta)
    rng = np.random.default_rng(SEED)
    drawn = [draw(rng, nominal, env, i) for i in range(N)]
    scs, fdom = [d[0] for d in drawn], np.array([d[1] for d in drawn])
    loops = {"hinf": (tuned, "hinf"), "mrac": (tuned, "mrac"),
             "paper before": (load("benchmarks/cases/zhang2005_recommended_before_retune.toml"), "hybrid"),
             "tuned before": (load("benchmarks/cases/zhang2005_tuned_before_retune.toml"), "hybrid"),
             "paper options before": (load("benchmarks/cases/zhang2005_recommended_before_guard_both.toml"), "hybrid"),
             "tuned options before": (load("benchmarks/cases/zhang2005_tuned_before_guard_both.toml"), "hybrid"),
             "tuned G_m zeros": (load("benchmarks/cases/zhang2005_tuned_gm_zeros.toml"), "hybrid"),
             "paper": (rec, "hybrid"),
             "tuned before observer": (load("benchmarks/cases/zhang2005_tuned_before_observer.toml"), "hybrid"),
             "tuned before held-out": (load("benchmarks/cases/zhang2005_tuned_before_heldout.toml"), "hybrid"),
             "tuned": (tuned, "hybrid"),
             "tuned observer": (load("benchmarks/cases/zhang2005_tuned_observer.toml"), "hybrid"),
             "tuned G_m zeros observer": (load("benchmarks/cases/zhang2005_tuned_gm_zeros_observer.toml"), "hybrid"),
             "tuned G_m zeros stroke": (load("benchmarks/cases/zhang2005_tuned_gm_zeros_stroke.toml"), "hybrid"),
             "tuned G_m zeros stroke observer": (load("benchmarks/cases/zhang2005_tuned_gm_zeros_stroke_observer.toml"),
                                                 "hybrid"),
             "tuned before guard zeros": (load("benchmarks/cases/zhang2005_tuned_before_guard_zeros.toml"), "hybrid"),
             "tuned graded": (with_options(tuned, guard_graded=True), "hybrid")}
    res = {}
    for name, (d, mode) in loops.items():
        t0 = time.process_time()
        ref = [x["xdd"] for x in res["hinf"]] if "hinf" in res else None
        res[name] = run_loop(d, scs, K, mode, ref=ref)
        print(f"{name}: {time.process_time() - t0:.1f} s CPU", flush=True)
    for x in res["hinf"]:
        x.pop("xdd")
    h = np.array([r["rms"] for r in res["hinf"]])
    h_ok = np.where(np.isfinite(h) & (h > 0), h, 1.0)
    below, above = fdom < 8.0, fdom >= 8.0
    amp_h = h > 1.2
    brng = np.random.default_rng(0)
    lines = []
    cmd = "python benchmarks/bench_hybrid_independent.py" + "".join(f" {a}" for a in sys.argv[1:])
    lines.append(f"# The hybrid on an independent scenario distribution\n\nCommand: `{cmd}` "
                 f"(N = {N}, seed {SEED}; the distribution is in the script's docstring).\n")
    hdr = ("| loop | overall (paired 95 %) | below 8 Hz | above 8 Hz | worst | > 1.02 x H-inf | "
           "amplifying (H-inf too) | diverged | max stroke mm | switches/run | post-jump 2 s (worst) |")
    lines += [hdr, "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    hp = np.array([r["pj"] for r in res["hinf"]])
    ratios, rows = {}, {}
    for name in loops:
        r = np.array([x["rms"] for x in res[name]])
        fail = ~np.isfinite(r)
        q = np.where(fail, FAIL, r / h_ok)
        ratios[name] = q
        lq = np.log(q)
        g, lo, hi = boot(lq, brng)
        gb = boot(lq[below], brng) if below.any() else (math.nan,) * 3
        ga = boot(lq[above], brng) if above.any() else (math.nan,) * 3
        ampl = fail | (r > 1.0)
        st = max(x["stroke"] for x in res[name] if math.isfinite(x["stroke"]))
        sw = np.mean([x["switches"] for x in res[name]])
        pj = np.array([x["pj"] for x in res[name]]) / hp
        pj = pj[np.isfinite(pj)]
        pjs = f"{math.exp(np.mean(np.log(pj))):.3f} ({pj.max():.3f})" if pj.size else "-"
        rows[name] = (f"{g:.3f} [{lo:.3f}, {hi:.3f}] | {gb[0]:.3f} [{gb[1]:.3f}, {gb[2]:.3f}] | "
                      f"{ga[0]:.3f} [{ga[1]:.3f}, {ga[2]:.3f}] | {q.max():.3f} | {int(np.sum(q > 1.02))} | "
                      f"{int(ampl.sum())} ({int(np.sum(ampl & (h > 1.0)))}) | {int(fail.sum())} | {1e3 * st:.2f} | "
                      f"{sw:.2f} | {pjs} |")
        lines.append(f"| {name} | {rows[name]}")
    head = len(lines) - len(loops) - 2
    four = ["The four loops, before and after (rows of the full table below):\n",
            hdr.replace("| loop |", "| loop | design |"), "| --- " + lines[head + 1]]
    for label, name, path in FOUR_LOOPS:
        four.append(f"| {label} | {path} | {rows[name]}")
    lines[head:head] = four + ["\nAll loops:\n"]
    lines.append(f"\n{int(below.sum())} scenarios below 8 Hz, {int(above.sum())} above; "
                 f"{sum(s.truth is not None for s in scs)} with a truth plant; "
                 f"{sum(len(s.jumps) > 0 for s in scs)} with jumps.\n")
    lines.append("Paired: after against before, same scenarios:\n")
    for a, b in (("tuned", "tuned before"), ("paper", "paper before"), ("tuned", "tuned options before"),
                 ("paper", "paper options before"), ("tuned G_m zeros", "tuned"), ("tuned observer", "tuned"),
                 ("tuned G_m zeros observer", "tuned"), ("tuned G_m zeros observer", "tuned G_m zeros"),
                 ("tuned G_m zeros stroke", "tuned"), ("tuned G_m zeros stroke", "tuned G_m zeros"),
                 ("tuned G_m zeros stroke observer", "tuned"), ("tuned", "tuned before observer"),
                 ("tuned", "tuned before held-out"),
                 ("tuned", "tuned before guard zeros"), ("tuned graded", "tuned")):
        g, lo, hi = boot(np.log(ratios[a] / ratios[b]), brng)
        lines.append(f"* {a} / {b}: geometric mean {g:.3f} [{lo:.3f}, {hi:.3f}]")
    lines.append(f"\nWhere H-inf alone amplifies (absolute RMS ratio > 1.2; {int(amp_h.sum())} scenarios): "
                 "each loop's absolute RMS ratio\n")
    if amp_h.any():
        lines.append("| scenario | " + " | ".join(loops) + " |")
        lines.append("| --- |" + " --- |" * len(loops))
        for i in np.flatnonzero(amp_h):
            lines.append(f"| {scs[i].name} ({'truth ' + scs[i].truth.components[0].kind if scs[i].truth else 'model'}, "
                         f"{len(scs[i].jumps)} jumps, {fdom[i]:.3g} Hz) | "
                         + " | ".join(f"{res[n][i]['rms']:.3f}" for n in loops) + " |")
    for name in loops:
        k = int(np.argmax(ratios[name]))
        lines.append(f"* worst of {name}: {scs[k].name} ({ratios[name][k]:.3f})")
    lines.append(f"\nSwitch transients: x'' energy over the {TRANSIENT_S} s after each switch / H-inf alone's over the same "
                 "0.5 s (geometric mean, largest, number of switches)\n")
    lines.append("| loop | H-inf -> MRAC | MRAC -> H-inf |")
    lines.append("| --- | --- | --- |")
    for name in loops:
        if name in ("hinf", "mrac"):
            continue
        cells = []
        for j in (0, 1):
            v = np.array([q for x in res[name] for q in x["transients"][j]])
            cells.append(f"{math.exp(np.mean(np.log(v))):.2f}, {v.max():.2f} ({v.size})" if v.size else "- (0)")
        lines.append(f"| {name} | {cells[0]} | {cells[1]} |")
    worst = np.argsort(-ratios["tuned"])[:8]
    lines.append("\nThe worst scenarios of tuned against H-inf alone:\n")
    lines.append("| scenario | f Hz | jumps | truth | tuned before | tuned options before | tuned before observer | tuned | "
                 "tuned G_m zeros | tuned observer | tuned G_m zeros observer |")
    lines.append("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    for i in worst:
        lines.append(f"| {scs[i].name} | {fdom[i]:.3g} | {len(scs[i].jumps)} | "
                     f"{scs[i].truth.components[0].kind if scs[i].truth else '-'} | {ratios['tuned before'][i]:.3f} | "
                     f"{ratios['tuned options before'][i]:.3f} | {ratios['tuned before observer'][i]:.3f} | "
                     f"{ratios['tuned'][i]:.3f} | {ratios['tuned G_m zeros'][i]:.3f} | "
                     f"{ratios['tuned observer'][i]:.3f} | {ratios['tuned G_m zeros observer'][i]:.3f} |")
    for name in ("tuned G_m zeros", "tuned G_m zeros observer", "tuned observer", "tuned G_m zeros stroke",
                 "tuned G_m zeros stroke observer", "tuned before guard zeros", "tuned graded"):
        w = np.argsort(-ratios[name])[:3]
        lines.append(f"* worst of {name}: " + ", ".join(f"{scs[i].name} {ratios[name][i]:.3f} (tuned {ratios['tuned'][i]:.3f})"
                                                          for i in w))
    lines += delay_reproducer(K, loops, env, nominal)
    write_report(lines, "benchmarks/results/hybrid_independent.md", t_cpu, t_wall, load_before)


if __name__ == "__main__":
    main()
