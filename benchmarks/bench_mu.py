"""Benchmark workbench.mu against dkpy 0.1.9 (SsvLmiBisection, DkIterAutoOrder).

dkpy lives in its own interpreter (``/work/venv-bench``: ``python3 -m venv
--system-site-packages /work/venv-bench && /work/venv-bench/bin/pip install
dkpy==0.1.9``) and is called through ``subprocess``; the frequency responses
are handed over in an ``.npz`` file so both tools see bit-identical data.

Usage::

    /work/venv/bin/python benchmarks/bench_mu.py [--quick] [--dkpy-python PATH] [--out FILE]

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

from workbench import mu  # noqa: E402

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
    t0 = time.perf_counter()
    K, N, mu, fit_info, info = dk.synthesize(eg["P"], eg["n_y"], eg["n_u"], omega, blocks)
    wall = time.perf_counter() - t0
    import control
    Kss = control.ss(K)
    np.savez(sys.argv[1], A=Kss.A, B=Kss.B, C=Kss.C, D=Kss.D)
    json.dump({"time": wall, "mu": float(mu), "order": int(Kss.nstates),
               "iterations": len(fit_info) if hasattr(fit_info, "__len__") else None}, open(sys.argv[1] + ".json", "w"))
""")


def crandn(rng, *shape):
    return rng.standard_normal(shape) + 1j * rng.standard_normal(shape)


def skogestad_p325():
    """The generalized plant of the distillation example (workbench.examples)."""
    from workbench.examples import skogestad_p325 as example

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
        from workbench import design, interconnect, hinf, norms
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


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--quick", action="store_true", help="fewer points / cases (smoke run)")
    ap.add_argument("--dkpy-python", default="/work/venv-bench/bin/python")
    ap.add_argument("--out", default=os.path.join(os.path.dirname(__file__), "results", "mu.md"))
    ap.add_argument("--no-dk", action="store_true")
    ap.add_argument("--stand-in", action="store_true", help="skip the paper loop, use the random 3x5 stand-in")
    ap.add_argument("--paper-riccati", action="store_true",
                    help="also try hinfsyn_riccati for the paper loop when the LMI K is not verified (slow)")
    ap.add_argument("--paper-cache", default=os.path.join(tempfile.gettempdir(), "workbench_bench_mu_paper_loop.npz"),
                    help="npz cache of the paper's closed loop ('' to disable)")
    args = ap.parse_args(argv)
    nf = 60 if args.quick else 300
    nrand = 30 if args.quick else 100
    ngap = 200 if args.quick else 2000
    log = []
    have_dkpy = os.path.exists(args.dkpy_python)
    tmp = tempfile.mkdtemp(prefix="bench_mu_")

    # ---- (a) paper loop and (b) random structured matrices: per-point time vs dkpy
    if args.stand_in:
        sys3x5, label = _stand_in()
        label = label.replace("the paper loop's K was not usable", "--stand-in given")
    else:
        sys3x5, label = paper_loop(log, args.paper_cache or None,
                                   ("hinfsyn_lmi", "hinfsyn_riccati") if args.paper_riccati else ("hinfsyn_lmi",))
    omega = np.logspace(-2, 4, nf)
    cases = {"paper": (mu.frequency_response(sys3x5, omega), [(1, 1), (4, 2)])}
    rng = np.random.default_rng(1)
    rand_structs = {"rand_1x1_4x2": [(1, 1), (4, 2)], "rand_2x2_1x1_2x1": [(2, 2), (1, 1), (2, 1)],
                    "rand_3scalars": [(1, 1), (1, 1), (1, 1)], "rand_2x2_x3": [(2, 2), (2, 2), (2, 2)]}
    for name, blocks in rand_structs.items():
        bs = mu.as_block_structure(blocks)
        cases[name] = (crandn(rng, nrand, *bs.m_shape), blocks)
    npz = os.path.join(tmp, "cases.npz")
    np.savez(npz, **{f"M_{k}": v[0] for k, v in cases.items()}, **{f"B_{k}": np.array(v[1]) for k, v in cases.items()})
    dk_out = {}
    if have_dkpy:
        t0 = time.perf_counter()
        subprocess.run([args.dkpy_python, "-c", DKPY_SSV, npz, npz + ".json"], check=True)
        dk_out = json.load(open(npz + ".json"))
        log.append(f"dkpy SSV subprocess total {time.perf_counter() - t0:.1f} s")
    else:
        log.append(f"dkpy interpreter {args.dkpy_python} not found: dkpy columns empty")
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
        bs = mu.as_block_structure(blocks)
        Ms = crandn(rng, ngap, *bs.m_shape)
        t0 = time.perf_counter()
        r = mu.mu_bounds(Ms, bs)
        dt = time.perf_counter() - t0
        g = r.gap
        gap_rows.append((name, ngap, np.median(g), np.quantile(g, 0.95), g.max(), 1e3 * dt / ngap))
    # mixed real/complex (LMI path): small sample
    mixed = []
    for name, blocks in {"[(-1,0),(1,1),(2,2)]": [(-1, 0), (1, 1), (2, 2)], "[(2,0),(1,1)]": [(2, 0), (1, 1)]}.items():
        bs = mu.as_block_structure(blocks)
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

    # ---- D-K iteration
    dk_rows = []
    if not args.no_dk:
        P = skogestad_p325()
        om = np.logspace(-3, 3, 61)
        from workbench import hinf
        for synth_name, n_it in (("hinfsyn_riccati", 4), ("hinfsyn_lmi", 2)):
            fn = getattr(hinf, synth_name)
            t0 = time.perf_counter()
            try:
                res = mu.dk_iteration(P, 2, 2, [(1, 1), (1, 1), (2, 2)], omega=om, max_iter=n_it, synthesize=fn)
                wall = time.perf_counter() - t0
                its = "; ".join(f"{i.mu_peak:.4f}/{i.gamma:.4f}/{i.controller_order}" for i in res.iterations)
                korder = control.ss(res.K).nstates if res.K is not None else -1
                stat = ", ".join(i.synthesis_status for i in res.iterations)
                dk_rows.append((f"workbench dk_iteration ({synth_name}, max_iter={n_it})", res.mu_peak, korder, wall,
                                f"{res.status} (synthesis: {stat})", its))
            except Exception as exc:
                dk_rows.append((f"workbench dk_iteration ({synth_name})", np.nan, -1, time.perf_counter() - t0,
                                repr(exc)[:80], ""))
        if have_dkpy:
            kfile = os.path.join(tmp, "dkpy_K.npz")
            try:
                subprocess.run([args.dkpy_python, "-c", DKPY_DK, kfile, "3"], check=True, timeout=1800)
                info = json.load(open(kfile + ".json"))
                Kd = np.load(kfile)
                from workbench.norms import lft_lower
                Kss = control.ss(Kd["A"], Kd["B"], Kd["C"], Kd["D"])
                rr = mu.mu_bounds(lft_lower(P, Kss, 2, 2), [(1, 1), (1, 1), (2, 2)], om)
                dk_rows.append(("dkpy DkIterAutoOrder (HinfSynSlicot, max_iterations=3)", info["mu"], info["order"],
                                info["time"], f"workbench mu of its K: {rr.peak_upper:.4f} (lower {rr.peak_lower:.4f})",
                                ""))
            except Exception as exc:
                dk_rows.append(("dkpy DkIterAutoOrder", np.nan, -1, np.nan, repr(exc)[:80], ""))

    # ---- write markdown
    L = []
    L.append("## μ bounds and D-K iteration (workbench.mu vs dkpy 0.1.9)\n")
    L.append("Command: `/work/venv/bin/python benchmarks/bench_mu.py" + (" --quick" if args.quick else "") + "`  ")
    L.append(f"Machine: {platform.machine()}, {os.cpu_count()} CPUs, Python {platform.python_version()}, "
             f"numpy {np.__version__}; run {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}; "
             f"load average at start {os.getloadavg()[0]:.1f} (shared machine: wall times are inflated by "
             f"other jobs, CPU (process) times less so; the speed-up is computed from CPU times).  ")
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
    if dk_rows:
        L.append("D-K iteration on dkpy's `example_skogestad2006_p325` (structure [(1,1),(1,1),(2,2)], "
                 "61 frequencies 1e-3..1e3; dkpy's documented result: μ = 1.03):\n")
        L.append("| method | μ peak | K order | wall s | status | per iteration μ/γ/order |")
        L.append("|---|---:|---:|---:|---|---|")
        for r in dk_rows:
            L.append(f"| {r[0]} | {r[1]:.4f} | {r[2]} | {r[3]:.1f} | {r[4]} | {r[5]} |")
    L.append("\nNotes: " + " ".join(s.rstrip(".") + "." for s in log))
    text = "\n".join(L) + "\n"
    os.makedirs(os.path.dirname(args.out), exist_ok=True)
    with open(args.out, "w") as fh:
        fh.write(text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
