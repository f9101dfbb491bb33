"""Benchmark workbench.analysis (mu_bounds, dk_iteration) against dkpy 0.1.9 (SsvLmiBisection, DkIterAutoOrder).

dkpy lives in its own interpreter (``/work/venv-bench``: ``python3 -m venv
--system-site-packages /work/venv-bench && /work/venv-bench/bin/pip install
dkpy==0.1.9``) and is called through ``subprocess``; the frequency responses
are handed over in an ``.npz`` file so both tools see bit-identical data.

Usage::

    /work/venv/bin/python benchmarks/bench_mu.py [--quick] [--only-dk | --no-dk] [--dkpy-python PATH] [--out FILE]
        [--dk-case NAME ...] [--dk-cache DIR] [--no-write]

Writes a markdown section (command, tables) to ``benchmarks/results/mu.md``.
Timings are wall-clock on this machine, single process (dkpy with
``n_jobs=None``, i.e. no joblib parallelism, so that per-point times compare
like with like).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import textwrap
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

import control  # noqa: E402

from workbench.analysis import mu  # noqa: E402
from workbench.analysis.blocks import as_block_structure  # noqa: E402
from workbench.lti.freq import default_grid, frequency_response  # noqa: E402

DKPY_SSV = textwrap.dedent("""
    import json, sys, time, numpy as np, dkpy
    data = np.load(sys.argv[1], allow_pickle=False)
    out = {}
    for key in data.files:
        if not key.startswith("M_"):
            continue
        name = key[2:]
        Ms = data[key]
        blocks = [dkpy.ComplexFullBlock(int(r), int(c)) for r, c in data["B_" + name]]
        ssv = dkpy.SsvLmiBisection(n_jobs=None)
        t0, c0 = time.perf_counter(), time.process_time()
        try:
            mu_w, _, _, info = ssv.compute_ssv(np.ascontiguousarray(np.moveaxis(Ms, 0, -1)), blocks)
            out[name] = {"time": time.perf_counter() - t0, "cpu": time.process_time() - c0,
                         "mu": [float(v) for v in np.asarray(mu_w).ravel()]}
        except BaseException as exc:  # Clarabel can panic (pyo3 PanicException is a BaseException)
            # retry point by point so one bad frequency does not lose the case
            mus, nfail = [], 0
            t0, c0 = time.perf_counter(), time.process_time()
            for k in range(Ms.shape[0]):
                try:
                    m_k, _, _, _ = ssv.compute_ssv(np.ascontiguousarray(Ms[k][:, :, None]), blocks)
                    mus.append(float(np.asarray(m_k).ravel()[0]))
                except BaseException:
                    mus.append(float("nan"))
                    nfail += 1
            out[name] = {"time": time.perf_counter() - t0, "cpu": time.process_time() - c0, "mu": mus,
                         "error": f"whole-grid call failed ({exc!r}); per-point retry: {nfail} points failed"}
    json.dump(out, open(sys.argv[2], "w"))
""")

DKPY_DK = textwrap.dedent("""
    import json, sys, time, numpy as np, dkpy
    eg = dkpy.example_skogestad2006_p325()
    dk = dkpy.DkIterAutoOrder(controller_synthesis=dkpy.HinfSynSlicot(),
                              structured_singular_value=dkpy.SsvLmiBisection(n_jobs=None),
                              d_scale_fit=dkpy.DScaleFitSlicot(), max_mu=1, max_mu_fit_error=1e-2,
                              max_iterations=int(sys.argv[2]), max_fit_order=4)
    omega = np.logspace(-3, 3, 61)
    blocks = [dkpy.ComplexFullBlock(1, 1), dkpy.ComplexFullBlock(1, 1), dkpy.ComplexFullBlock(2, 2)]
    t0, c0 = time.perf_counter(), time.process_time()
    K, N, mu, fit_info, info = dk.synthesize(eg["P"], eg["n_y"], eg["n_u"], omega, blocks)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    import control
    Kss = control.ss(K)
    np.savez(sys.argv[1], A=Kss.A, B=Kss.B, C=Kss.C, D=Kss.D)
    json.dump({"time": wall, "cpu": cpu, "mu": float(np.max(mu)), "order": int(Kss.nstates),
               "iterations": len(fit_info) if hasattr(fit_info, "__len__") else None}, open(sys.argv[1] + ".json", "w"))
""")


def crandn(rng, *shape):
    return rng.standard_normal(shape) + 1j * rng.standard_normal(shape)


def skogestad_p325():
    """The generalized plant of the distillation example (workbench.problems.examples)."""
    from workbench.problems.examples import skogestad_p325 as example

    return example()[0]


def paper_loop(log, cache=None, synth_names=("hinfsyn_lmi",)):
    """The paper's 3x5 closed loop if design -> P -> K works and is stable, else a stand-in.

    ``cache``: an .npz path; when it exists the closed loop (A, B, C, D, label) is read from
    it instead of re-running the synthesis (minutes on a loaded machine), else written to it.
    """
    if cache:
        import hashlib
        root = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")
        h = hashlib.sha1(repr(synth_names).encode())
        for rel in ("workbench/hinf.py", "workbench/interconnect.py", "workbench/lti.py", "designs/zhang2005.toml"):
            try:
                h.update(open(os.path.join(root, rel), "rb").read())
            except OSError:
                pass
        cache = cache.replace(".npz", f"_{h.hexdigest()[:12]}.npz")  # stale when hinf/design change
    if cache and os.path.exists(cache):
        z = np.load(cache)
        log.append(f"paper loop read from cache {cache}")
        return control.ss(z["A"], z["B"], z["C"], z["D"]), str(z["label"])
    sys_, label = _paper_loop(log, synth_names)
    if cache:
        s = control.ss(sys_)
        np.savez(cache, A=s.A, B=s.B, C=s.C, D=s.D, label=label)
    return sys_, label


def _stand_in():
    rng = np.random.default_rng(2005)
    A = rng.standard_normal((20, 20))
    A = A - (np.linalg.eigvals(A).real.max() + 0.5) * np.eye(20)
    sys_ = control.ss(A, rng.standard_normal((20, 5)), rng.standard_normal((3, 20)), 0.1 * rng.standard_normal((3, 5)))
    return sys_, "STAND-IN: random stable 3x5 system with 20 states (the paper loop's K was not usable)"


def _paper_loop(log, synth_names=("hinfsyn_lmi",)):
    """Closed loop of the paper: a verified K if possible, else the loop with the unverified K."""
    unverified = None
    try:
        from workbench.design import model as design
        from workbench import plant as interconnect
        from workbench.synthesis import strategy as hinf
        from workbench.lti import norms
        d = design.load(os.path.join(os.path.dirname(__file__), "..", "designs", "zhang2005.toml"))
        P = interconnect.generalized_plant(d)
        for name in synth_names:
            fn = getattr(hinf, name, None)
            if fn is None:
                continue
            t0 = time.perf_counter()
            r = fn(P, 2, 1)
            log.append(f"paper loop: {name} status={r.status}, ok={r.ok}, gamma={r.gamma:.4g} "
                       f"({time.perf_counter() - t0:.1f} s wall)")
            if r.K is None:
                continue
            N = norms.lft_lower(P, r.K, 2, 1)
            N3 = N[[0, 1, 2], [0, 1, 2, 3, 4]]
            if r.ok and norms.is_stable(N):
                return N3, f"paper closed loop (K from {name}, {N.nstates} states)"
            if unverified is None:
                unverified = (N3, f"paper closed loop with the UNVERIFIED K of {name} (status {r.status}, "
                                  f"closed loop stable: {norms.is_stable(N)}; {N.nstates} states): "
                                  f"timing/accuracy only, its μ values mean nothing")
    except Exception as exc:  # pragma: no cover - benchmark robustness
        log.append(f"paper loop unavailable: {exc!r}")
    return unverified if unverified is not None else _stand_in()


def time_ours(Ms, bs, repeats=3):
    """Best-of-``repeats`` wall and CPU (process) time of a full mu_bounds call."""
    best, cpu, res = np.inf, np.inf, None
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        res = mu.mu_bounds(Ms, bs)
        best = min(best, time.perf_counter() - t0)
        cpu = min(cpu, time.process_time() - c0)
    return best, cpu, res


def bench_bounds(args, log, have_dkpy, tmp):
    """(a) paper loop and (b) random structured matrices vs dkpy's SsvLmiBisection; markdown lines."""
    nf = 60 if args.quick else 300
    nrand = 30 if args.quick else 100
    ngap = 200 if args.quick else 2000
    # ---- (a) paper loop and (b) random structured matrices: per-point time vs dkpy
    if args.stand_in:
        sys3x5, label = _stand_in()
        label = label.replace("the paper loop's K was not usable", "--stand-in given")
    else:
        sys3x5, label = paper_loop(log, args.paper_cache or None,
                                   ("hinfsyn_lmi", "hinfsyn_riccati") if args.paper_riccati else ("hinfsyn_lmi",))
    omega = np.logspace(-2, 4, nf)
    cases = {"paper": (frequency_response(sys3x5, omega), [(1, 1), (4, 2)])}
    rng = np.random.default_rng(1)
    rand_structs = {"rand_1x1_4x2": [(1, 1), (4, 2)], "rand_2x2_1x1_2x1": [(2, 2), (1, 1), (2, 1)],
                    "rand_3scalars": [(1, 1), (1, 1), (1, 1)], "rand_2x2_x3": [(2, 2), (2, 2), (2, 2)]}
    for name, blocks in rand_structs.items():
        bs = as_block_structure(blocks)
        cases[name] = (crandn(rng, nrand, *bs.m_shape), blocks)
    npz = os.path.join(tmp, "cases.npz")
    np.savez(npz, **{f"M_{k}": v[0] for k, v in cases.items()}, **{f"B_{k}": np.array(v[1]) for k, v in cases.items()})
    dk_out = {}
    if have_dkpy:
        t0 = time.perf_counter()
        subprocess.run([args.dkpy_python, "-c", DKPY_SSV, npz, npz + ".json"], check=True)
        dk_out = json.load(open(npz + ".json"))
        log.append(f"dkpy SSV subprocess total {time.perf_counter() - t0:.1f} s")
    rows = []
    for name, (Ms, blocks) in cases.items():
        mu.mu_bounds(Ms[:2], blocks)  # warm imports/caches
        t, cpu, res = time_ours(Ms, blocks)
        n = Ms.shape[0]
        ours_ms, ours_cpu = 1e3 * t / n, 1e3 * cpu / n
        d = dk_out.get(name, {})
        if "mu" in d:
            dmu = np.asarray(d["mu"])
            dk_ms, dk_cpu = 1e3 * d["time"] / n, 1e3 * d["cpu"] / n
            rel = (res.upper - dmu) / dmu
            rel = rel[np.isfinite(rel)]
            if "error" in d:
                log.append(f"dkpy on {name}: {d['error']}")
            rows.append((name, n, ours_ms, ours_cpu, dk_ms, dk_cpu, dk_cpu / ours_cpu, np.abs(rel).max(),
                         rel.max(), res.gap.max()))
        else:
            rows.append((name, n, ours_ms, ours_cpu, np.nan, np.nan, np.nan, np.nan, np.nan, res.gap.max()))
            if "error" in d:
                log.append(f"dkpy on {name}: {d['error']}")
    # ---- accuracy: gap distribution on random matrices
    gap_rows = []
    gap_structs = {"[(1,1),(4,2)]": [(1, 1), (4, 2)], "[(2,2),(1,1),(2,1)]": [(2, 2), (1, 1), (2, 1)],
                   "3 x (1,1)": [(1, 1)] * 3, "4 x (1,1) (not exact)": [(1, 1)] * 4,
                   "[(2,2)]*4 (not exact)": [(2, 2)] * 4, "[(1,2),(2,1),(1,1),(2,2)] (not exact)":
                   [(1, 2), (2, 1), (1, 1), (2, 2)]}
    for name, blocks in gap_structs.items():
        bs = as_block_structure(blocks)
        Ms = crandn(rng, ngap, *bs.m_shape)
        t0 = time.perf_counter()
        r = mu.mu_bounds(Ms, bs)
        dt = time.perf_counter() - t0
        g = r.gap
        gap_rows.append((name, ngap, np.median(g), np.quantile(g, 0.95), g.max(), 1e3 * dt / ngap))
    # mixed real/complex (LMI path): small sample
    mixed = []
    for name, blocks in {"[(-1,0),(1,1),(2,2)]": [(-1, 0), (1, 1), (2, 2)], "[(2,0),(1,1)]": [(2, 0), (1, 1)]}.items():
        bs = as_block_structure(blocks)
        nm = 10 if args.quick else 40
        Ms = crandn(rng, nm, *bs.m_shape)
        t0 = time.perf_counter()
        r = mu.mu_bounds(Ms, bs)
        dt = time.perf_counter() - t0
        mixed.append((name, nm, np.median(r.gap), np.quantile(r.gap, 0.95), r.gap.max(), 1e3 * dt / nm))
    # adaptive grid on the paper loop
    t0 = time.perf_counter()
    ra = mu.mu_bounds(sys3x5, [(1, 1), (4, 2)])
    t_ad = time.perf_counter() - t0

    L = []
    L.append(f"Case `paper`: {label}; {nf} log-spaced frequencies 1e-2..1e4 rad/s, structure [(1,1),(4,2)].  ")
    L.append("Random cases: i.i.d. complex Gaussian matrices.  workbench time = full `mu_bounds` call "
             "(upper bound **and** certified lower bound, fixed grid, best of 3); dkpy = "
             "`SsvLmiBisection(n_jobs=None).compute_ssv` (upper bound only).\n")
    L.append("| case | points | workbench ms/pt wall | workbench ms/pt CPU | dkpy ms/pt wall | dkpy ms/pt CPU "
             "| speed-up (CPU) | max rel. diff of upper | max (ours−dkpy)/dkpy | max gap (ours) |")
    L.append("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for r in rows:
        L.append(f"| {r[0]} | {r[1]} | {r[2]:.3f} | {r[3]:.3f} | {r[4]:.1f} | {r[5]:.1f} | {r[6]:.0f}× | "
                 f"{r[7]:.2e} | {r[8]:.2e} | {r[9]:.2e} |")
    L.append("\nRelative gap (upper − lower)/upper of workbench bounds on random matrices "
             "(≤ 3 full blocks: the D-scaled bound is exact, so the gap measures the solver; "
             "more blocks: the gap includes the true conservatism of the bound):\n")
    L.append("| structure | matrices | median gap | 95th pct | max | ms/pt |")
    L.append("|---|---:|---:|---:|---:|---:|")
    for r in gap_rows + mixed:
        L.append(f"| {r[0]} | {r[1]} | {r[2]:.2e} | {r[3]:.2e} | {r[4]:.2e} | {r[5]:.2f} |")
    L.append(f"\n(Structures with repeated/real blocks use the cvxpy D–G LMI path: `{mixed[0][0]}`, `{mixed[1][0]}`.)\n")
    L.append(f"Adaptive grid on the `paper` case (default grid + refinement): peak μ̄ = {ra.peak_upper:.6g} "
             f"(μ_ = {ra.peak_lower:.6g}) at {ra.peak_omega:.5g} rad/s, {ra.omega.size} points, "
             f"{ra.n_refinements} refinement rounds, status `{ra.status}`, {t_ad:.2f} s.\n")
    return L


DK_HEADING = "### D-K iteration"


def _progress(case, it):
    print(f"[{time.strftime('%H:%M:%S')}] {case}: iteration {it.index} mu {it.mu_peak:.5f}/{it.mu_peak_lower:.5f} "
          f"gamma {it.gamma:.5f} (bound {it.gamma_bound:.5f}) order {it.controller_order} fits {it.fit_orders} "
          f"fit error {it.fit_error:.4f} {it.k_step} {it.synthesis_status} {it.time_s:.0f} s", file=sys.stderr,
          flush=True)


def _dk_row(label, res, wall, cpu, P, nmeas, ncon, blocks, om):
    """One table row of a workbench D-K run, its K re-verified on the unscaled loop."""
    from workbench.lti.norms import is_stable, lft_lower
    if res.K is None:
        return (label, np.nan, np.nan, -1, wall, cpu, f"{res.status}: {res.reason[:120]}", "")
    N = lft_lower(P, res.K, nmeas, ncon)
    rr = mu.mu_bounds(N, blocks, om, adaptive=True)
    its = "; ".join(f"{i.mu_peak:.4f}/{i.mu_peak_lower:.4f}/{i.gamma:.4f}/{i.controller_order}"
                    + (f" [{i.k_step}]" if "(" in i.k_step else "")
                    for i in res.iterations)
    stat = f"{res.status}, best iteration {res.best_iteration}, stable {is_stable(N)}"
    return (label, rr.peak_upper, rr.peak_lower, res.controller_order, wall, cpu, stat, its)


DK_CASES = ("skogestad_lmi", "skogestad_riccati", "skogestad_dkpy", "paper")


def _dk_case(name, args, have_dkpy, tmp):
    """One D-K case -> list of table rows (tuples) and notes."""
    from workbench.analysis import dk
    from workbench.synthesis import strategy as hinf
    from workbench.lti.norms import is_stable, lft_lower
    blocks = [(1, 1), (1, 1), (2, 2)]
    om = np.logspace(-3, 3, 61)
    n_it = 3 if args.quick else 6
    if name in ("skogestad_lmi", "skogestad_riccati"):
        P = skogestad_p325()
        synth_name = "hinfsyn_" + name.split("_")[1]
        fn = getattr(hinf, synth_name)
        t0, c0 = time.perf_counter(), time.process_time()
        try:
            res = dk.dk_iteration(P, 2, 2, blocks, omega=om, max_iter=n_it, synthesize=fn,
                                  callback=lambda it: _progress(f"skogestad {synth_name}", it))
            return [_dk_row(f"workbench dk_iteration ({synth_name} K step, max_iter={n_it})", res,
                            time.perf_counter() - t0, time.process_time() - c0, P, 2, 2, blocks, om)]
        except Exception as exc:
            return [(f"workbench dk_iteration ({synth_name})", np.nan, np.nan, -1, time.perf_counter() - t0,
                     time.process_time() - c0, repr(exc)[:120], "")]
    if name == "skogestad_dkpy":
        if not have_dkpy:
            return []
        P = skogestad_p325()
        kfile = os.path.join(tmp, "dkpy_K.npz")
        try:
            subprocess.run([args.dkpy_python, "-c", DKPY_DK, kfile, "3"], check=True, timeout=3600)
            info = json.load(open(kfile + ".json"))
            Kd = np.load(kfile)
            Kss = control.ss(Kd["A"], Kd["B"], Kd["C"], Kd["D"])
            N = lft_lower(P, Kss, 2, 2)
            rr = mu.mu_bounds(N, blocks, om, adaptive=True)
            return [("dkpy DkIterAutoOrder (HinfSynSlicot, max_iterations=3)", rr.peak_upper, rr.peak_lower,
                     info["order"], info["time"], info.get("cpu", np.nan),
                     f"dkpy's own μ {info['mu']:.4f}; stable {is_stable(N)}", "")]
        except Exception as exc:
            return [("dkpy DkIterAutoOrder", np.nan, np.nan, -1, np.nan, np.nan, repr(exc)[:120], "")]
    if name == "paper":
        rows = []
        try:
            from workbench.design import model as design
            from workbench import plant as interconnect
            d = design.load(os.path.join(os.path.dirname(__file__), "..", "designs", "zhang2005.toml"))
            Pp = interconnect.generalized_plant(d)
            bp = list(d.uncertainty_structure)
            t0, c0 = time.perf_counter(), time.process_time()
            res = dk.dk_iteration(Pp, 2, 1, bp, max_iter=n_it, synth_options={"backoff": d.synthesis.backoff},
                                  callback=lambda it: _progress("paper", it))
            wall, cpu = time.perf_counter() - t0, time.process_time() - c0
            first = res.iterations[0]
            if first.K is not None:
                r0 = mu.mu_bounds(lft_lower(Pp, first.K, 2, 1), bp)
                rows.append(("H∞ controller (hinfsyn_lmi, iteration 0)", r0.peak_upper, r0.peak_lower,
                             first.controller_order, np.nan, np.nan, first.synthesis_status, ""))
            rows.append(_dk_row(f"workbench dk_iteration (hinfsyn_lmi K step, max_iter={n_it})", res, wall, cpu,
                                Pp, 2, 1, bp, default_grid(Pp, 80)))
        except Exception as exc:
            rows.append(("workbench dk_iteration on the paper design", np.nan, np.nan, -1, np.nan, np.nan,
                         repr(exc)[:120], ""))
        return rows
    raise SystemExit(f"unknown D-K case {name!r}; expected one of {DK_CASES}")


def bench_dk(args, log, have_dkpy, tmp):
    """D-K iteration: ours (LMI and Riccati K steps) and dkpy DkIterAutoOrder on S&P p.325,
    and the paper design's D-K against its H∞ controller; markdown lines.

    With ``--dk-cache DIR`` each case's rows are stored in ``DIR/NAME.json`` and
    re-used when present, so the cases can run in separate processes
    (``--dk-case NAME --no-write``) and be assembled by a final run."""
    cases = args.dk_case or list(DK_CASES)
    out = {}
    for name in cases:
        path = os.path.join(args.dk_cache, name + ".json") if args.dk_cache else None
        if path and os.path.exists(path):
            rec = json.load(open(path))
            out[name] = [tuple(r) for r in rec["rows"]]
            log.append(f"D-K case {name}: rows from {path} (run {rec['started']}, load average {rec['load']:.1f}, "
                       f"{rec['machine']})")
            continue
        started, load = time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime()), os.getloadavg()[0]
        out[name] = _dk_case(name, args, have_dkpy, tmp)
        if path:
            os.makedirs(args.dk_cache, exist_ok=True)
            json.dump({"rows": [[float(x) if isinstance(x, (float, np.floating)) else x for x in r]
                                for r in out[name]],
                       "started": started, "load": load, "machine": f"{platform.machine()}, {os.cpu_count()} CPUs"},
                      open(path, "w"))
    rows = out.get("skogestad_lmi", []) + out.get("skogestad_riccati", []) + out.get("skogestad_dkpy", [])
    paper = out.get("paper", [])
    L = [DK_HEADING + "\n",
         "D-K iteration on dkpy's `example_skogestad2006_p325` (structure [(1,1),(1,1),(2,2)], 61 frequencies "
         "1e-3..1e3; dkpy's documented result μ = 1.03; S&P 2006 report 1.02).  μ columns: every controller "
         "re-verified with workbench `mu_bounds` (upper and certified lower bound) on the unscaled closed loop, "
         "61-point grid plus adaptive refinement.  Per iteration: μ upper/μ lower/γ of the scaled K step/order "
         "(K step named where it was not the plain one).\n",
         "| method | μ peak (upper) | μ lower | K order | wall s | CPU s | status | per iteration |",
         "|---|---:|---:|---:|---:|---:|---|---|"]
    for r in rows:
        L.append(f"| {r[0]} | {r[1]:.4f} | {r[2]:.4f} | {r[3]} | {r[4]:.1f} | {r[5]:.1f} | {r[6]} | {r[7]} |")
    L.append("\nThe paper design (`designs/zhang2005.toml`, structure [(1,1),(4,2)], default D-K grid from the "
             "plant's poles and zeros; dkpy fails on this plant, see the synthesis benchmark):\n")
    L.append("| controller | μ peak (upper) | μ lower | K order | wall s | CPU s | status | per iteration |")
    L.append("|---|---:|---:|---:|---:|---:|---|---|")
    for r in paper:
        L.append(f"| {r[0]} | {r[1]:.4f} | {r[2]:.4f} | {r[3]} | {r[4]:.1f} | {r[5]:.1f} | {r[6]} | {r[7]} |")
    return L


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--quick", action="store_true", help="fewer points / cases (smoke run)")
    ap.add_argument("--dkpy-python", default="/work/venv-bench/bin/python")
    ap.add_argument("--out", default=os.path.join(os.path.dirname(__file__), "results", "mu.md"))
    ap.add_argument("--no-dk", action="store_true")
    ap.add_argument("--only-dk", action="store_true",
                    help="run only the D-K part; keep the μ-bound section of the existing --out file")
    ap.add_argument("--dk-case", action="append", choices=DK_CASES,
                    help="run only this D-K case (repeatable; default: all)")
    ap.add_argument("--dk-cache", default="", help="directory of per-case D-K rows (re-used when present)")
    ap.add_argument("--no-write", action="store_true", help="do not write --out (fill --dk-cache only)")
    ap.add_argument("--stand-in", action="store_true", help="skip the paper loop, use the random 3x5 stand-in")
    ap.add_argument("--paper-riccati", action="store_true",
                    help="also try hinfsyn_riccati for the paper loop when the LMI K is not verified (slow)")
    ap.add_argument("--paper-cache", default=os.path.join(tempfile.gettempdir(), "workbench_bench_mu_paper_loop.npz"),
                    help="npz cache of the paper's closed loop ('' to disable)")
    args = ap.parse_args(argv)
    log = []
    have_dkpy = os.path.exists(args.dkpy_python)
    if not have_dkpy:
        log.append(f"dkpy interpreter {args.dkpy_python} not found: dkpy columns empty")
    tmp = tempfile.mkdtemp(prefix="bench_mu_")
    load0 = os.getloadavg()[0]
    started = time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())
    cmd = "/work/venv/bin/python benchmarks/bench_mu.py" + (" --quick" if args.quick else "")
    if args.only_dk:
        old = open(args.out).read().splitlines() if os.path.exists(args.out) else []
        cut = next((i for i, ln in enumerate(old) if ln.startswith(DK_HEADING) or ln.startswith("D-K iteration on")),
                   len(old))
        notes = next((ln for ln in old if ln.startswith("Notes: ")), "")
        L_bounds = [ln for ln in old[:cut]]
        how = (f"`{cmd} --only-dk`" if not args.dk_cache else
               f"`{cmd} --only-dk --dk-cache DIR`, assembled {started} from per-case runs "
               f"(`--dk-case NAME --dk-cache DIR --no-write`, start times and load averages in the notes at the end; "
               f"cases run concurrently, so their wall times include each other's load)")
        L_bounds.insert(min(4, len(L_bounds)), f"(μ-bound tables below: kept from the full run of "
                                                f"that date; the D-K section at the end re-run with {how}.  "
                                                f"{'Earlier ' + notes if notes else ''})\n")
        L = L_bounds
    else:
        L = ["## μ bounds and D-K iteration (workbench.analysis: mu_bounds, dk_iteration vs dkpy 0.1.9)\n",
             f"Command: `{cmd}`  ",
             f"Machine: {platform.machine()}, {os.cpu_count()} CPUs, Python {platform.python_version()}, "
             f"numpy {np.__version__}; run {started}; load average at start {load0:.1f} (shared machine: wall "
             f"times are inflated by other jobs, CPU (process) times less so; the speed-up is computed from CPU "
             f"times).  "]
        L += bench_bounds(args, log, have_dkpy, tmp)
    if not args.no_dk:
        L += bench_dk(args, log, have_dkpy, tmp)
        L.append(f"\nLoad average at the end of the D-K part: {os.getloadavg()[0]:.1f}.")
    if log:
        L.append("\nNotes: " + " ".join(s.rstrip(".") + "." for s in log))
    text = "\n".join(L) + "\n"
    if args.no_write:
        print(text)
        return 0
    os.makedirs(os.path.dirname(args.out), exist_ok=True)
    with open(args.out, "w") as fh:
        fh.write(text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
