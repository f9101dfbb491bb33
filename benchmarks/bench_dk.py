"""D-K iteration in one run: workbench dk_iteration (LMI K steps) vs dkpy 0.1.9 DkIterAutoOrder.

Cases: Skogestad & Postlethwaite (2006) p. 325 (dkpy's ``example_skogestad2006_p325``;
S&P report μ = 1.02 after three iterations) and the paper design (``designs/zhang2005.toml``).
Both tools run in this interpreter's environment, one after the other, single-threaded
(``OMP_NUM_THREADS = OPENBLAS_NUM_THREADS = 1``, set before numpy is imported; dkpy in a
subprocess with the same environment, ``SsvLmiBisection(n_jobs=None)``). CPU seconds are
``time.process_time()`` around the D-K call of each tool. Every controller is re-verified
here: closed-loop poles of ``F_l(P, K)`` and the μ upper and certified lower bound of
:func:`workbench.analysis.mu.mu_bounds` on the unscaled loop (the D-K grid plus adaptive
refinement), for dkpy's controller as for ours.

Usage::

    python benchmarks/bench_dk.py [--max-iter 8] [--write]
"""

from __future__ import annotations

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_v] = "1"

import argparse  # noqa: E402
import json  # noqa: E402
import platform  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import textwrap  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

import control  # noqa: E402

from workbench.analysis.dk import dk_iteration  # noqa: E402
from workbench.analysis.mu import mu_bounds  # noqa: E402
from workbench.artefacts import atomic_write_text  # noqa: E402
from workbench.lti.freq import default_grid, frequency_response  # noqa: E402
from workbench.lti.norms import is_stable, lft_lower  # noqa: E402

OUT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "results", "dk.md")

DKPY = textwrap.dedent("""
    import json, sys, time, numpy as np, control, dkpy
    z = np.load(sys.argv[1])
    P = control.ss(z["A"], z["B"], z["C"], z["D"])
    blocks = [dkpy.ComplexFullBlock(int(r), int(c)) for r, c in z["blocks"]]
    dk = dkpy.DkIterAutoOrder(controller_synthesis=dkpy.HinfSynSlicot(),
                              structured_singular_value=dkpy.SsvLmiBisection(n_jobs=None),
                              d_scale_fit=dkpy.DScaleFitSlicot(), max_mu=1, max_mu_fit_error=1e-2,
                              max_iterations=int(z["max_iter"]), max_fit_order=4)
    c0 = time.process_time()
    out = {}
    try:
        K, N, mu, fit_info, info = dk.synthesize(P, int(z["nmeas"]), int(z["ncon"]), z["omega"], blocks)
        out["cpu"] = time.process_time() - c0
        Kss = control.ss(K)
        out.update(mu=float(np.max(mu)), order=int(Kss.nstates),
                   iterations=len(fit_info) if hasattr(fit_info, "__len__") else None,
                   A=Kss.A.tolist(), B=Kss.B.tolist(), C=Kss.C.tolist(), D=Kss.D.tolist())
    except BaseException as exc:  # Clarabel / SLICOT failures (pyo3 panics are BaseException)
        out.update(cpu=time.process_time() - c0, error=repr(exc)[:200])
    json.dump(out, open(sys.argv[2], "w"))
""")


def p325():
    from workbench.problems.examples import skogestad_p325
    return skogestad_p325()[0], 2, 2, [(1, 1), (1, 1), (2, 2)], np.logspace(-3, 3, 61), {}


def paper():
    from workbench.design.model import load
    from workbench.plant import generalized_plant
    d = load(os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "designs", "zhang2005.toml"))
    P = generalized_plant(d)
    return P, 2, 1, [tuple(b) for b in d.uncertainty_structure], None, {"backoff": d.synthesis.backoff}


def verify(P, K, nmeas, ncon, blocks, omega):
    """(stable, μ upper, μ lower, max Re of the closed-loop poles) of the unscaled loop, recomputed here."""
    N = lft_lower(P, K, nmeas, ncon)
    pmax = float(np.max(np.linalg.eigvals(control.ss(N).A).real))
    if not is_stable(N):
        return False, np.inf, np.nan, pmax
    r = mu_bounds(N, blocks, omega, adaptive=True)
    return True, float(r.peak_upper), float(r.peak_lower), pmax


def nyquist_check(P, K, nmeas, ncon):
    """Generalized Nyquist test of the loop ``u = K y, y = P22 u``, a diagnostic next to the
    eigenvalue test (it does not replace it in the table): with ``P22`` and ``K`` stable (their
    eigenvalues), ``F_l(P, K)`` is stable iff ``det(I − P22 K(jω))`` does not encircle 0.
    Returns ``(open-loop stable, encirclements over ω ∈ (−∞, ∞), min_ω |det|)`` on 0 ∪ 1e-8..1e6 rad/s
    (20 000 points; real systems: twice the phase change over ω ≥ 0)."""
    Ps = control.ss(P)
    P22 = control.ss(Ps.A, Ps.B[:, -ncon:], Ps.C[-nmeas:], Ps.D[-nmeas:, -ncon:])
    Kss = control.ss(K)
    ol = bool(is_stable(P22) and is_stable(Kss))
    w = np.r_[0.0, np.logspace(-8, 6, 20000)]
    L = frequency_response(P22, w) @ frequency_response(Kss, w)
    det = np.linalg.det(np.eye(nmeas) - L)
    ph = np.unwrap(np.angle(det))
    return ol, float(2 * (ph[-1] - ph[0]) / (2 * np.pi)), float(np.abs(det).min())


def ours(P, nmeas, ncon, blocks, omega, synth, max_iter):
    c0 = time.process_time()
    res = dk_iteration(P, nmeas, ncon, blocks, omega=omega, max_iter=max_iter, synth_options=synth)
    cpu = time.process_time() - c0
    om = res.mu.omega if res.mu is not None else omega
    stable, up, lo, pmax = (verify(P, res.K, nmeas, ncon, blocks, om) if res.K is not None
                            else (False, np.nan, np.nan, np.nan))
    steps = "; ".join(f"{it.mu_peak:.4f} ({it.k_step.split(' ')[0]}, {it.cpu_s:.1f}+{it.dstep_cpu_s:.1f} s)"
                      for it in res.iterations)
    rest = cpu - sum(it.cpu_s + it.dstep_cpu_s for it in res.iterations)
    return dict(tool="workbench dk_iteration (hinfsyn_lmi K steps)", mu=up, mu_lower=lo, order=res.controller_order,
                cpu=cpu, iterations=len(res.iterations), stable=stable, max_real_pole=pmax,
                note=(f"{res.status}; best iteration {res.best_iteration}; per K step μ (route, K+D CPU s): {steps}; "
                      f"other {rest:.1f} s (final adaptive μ)"),
                all_lmi=all(it.k_step.startswith("hinfsyn_lmi") for it in res.iterations))


def dkpy_run(P, nmeas, ncon, blocks, omega, max_iter, tmp, timeout):
    Pss = control.ss(P)
    om = default_grid(Pss, 80, dc=False, tail_decades=0) if omega is None else omega
    f = os.path.join(tmp, "case.npz")
    np.savez(f, A=Pss.A, B=Pss.B, C=Pss.C, D=Pss.D, blocks=np.array(blocks), nmeas=nmeas, ncon=ncon,
             omega=om, max_iter=max_iter)
    try:
        subprocess.run([sys.executable, "-c", DKPY, f, f + ".json"], check=True, timeout=timeout,
                       env=dict(os.environ))
        out = json.load(open(f + ".json"))
    except subprocess.TimeoutExpired:
        out = {"cpu": np.nan, "error": f"did not return within {timeout} s"}
    except subprocess.CalledProcessError as exc:
        out = {"cpu": np.nan, "error": f"subprocess failed ({exc.returncode})"}
    row = dict(tool="dkpy 0.1.9 DkIterAutoOrder (HinfSynSlicot, SsvLmiBisection, max_fit_order=4)",
               cpu=out["cpu"], iterations=out.get("iterations"), order=out.get("order", -1))
    if "error" in out:
        return dict(row, mu=np.nan, mu_lower=np.nan, stable=False, max_real_pole=np.nan, note=out["error"])
    K = control.ss(*(np.array(out[k]) for k in "ABCD"))
    stable, up, lo, pmax = verify(Pss, K, nmeas, ncon, blocks, om)
    note = f"dkpy's own μ peak {out['mu']:.4f}"
    if stable:
        # dkpy judges μ on its grid points only; where the re-verified peak (adaptive grid)
        # is far above dkpy's own, say where it lies and what the same grid alone gives
        N = lft_lower(Pss, K, nmeas, ncon)
        g = mu_bounds(N, blocks, om, adaptive=False)
        a = mu_bounds(N, blocks, om, adaptive=True)
        if a.peak_upper > 1.01 * g.peak_upper:
            where = ("below the grid" if a.peak_omega < om[0] else "above the grid" if a.peak_omega > om[-1]
                     else "between grid points")
            note += (f"; our μ on the same {len(om)} grid points alone {g.peak_upper:.4f}, the adaptive grid "
                     f"finds the peak {a.peak_upper:.4f} (certified lower bound {a.peak_lower:.4f}) at "
                     f"{a.peak_omega:.4g} rad/s, {where}")
    if not stable:
        # Why the eigenvalue test fails (see the notes in dk.md): the Nyquist verdict on the
        # transfer functions, and the μ the loop would have if that verdict is taken.
        ol, wind, dmin = nyquist_check(Pss, K, nmeas, ncon)
        note += (f"; eigenvalue test fails (max Re {pmax:.3g}, ‖A_K‖ {np.linalg.norm(K.A, 2):.2g}); "
                 f"generalized Nyquist: open loop stable {ol}, {wind:.2f} encirclements, "
                 f"min |det(I − P22 K)| {dmin:.3g}")
        if ol and abs(wind) < 0.5:
            r = mu_bounds(lft_lower(Pss, K, nmeas, ncon), blocks, om, adaptive=True)
            note += f"; μ of that loop if taken as stable: {r.peak_upper:.4f} (lower {r.peak_lower:.4f})"
    return dict(row, mu=up, mu_lower=lo, stable=stable, max_real_pole=pmax, note=note)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--max-iter", type=int, default=8,
                    help="K steps of each tool (dkpy: max_iterations); 8 for p325 to pass mu 1.01")
    ap.add_argument("--dkpy-timeout", type=float, default=600.0)
    ap.add_argument("--cases", default="p325,paper")
    ap.add_argument("--write", action="store_true", help=f"write {OUT}")
    args = ap.parse_args(argv)
    started, load0 = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()), os.getloadavg()[0]
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for name in args.cases.split(","):
            P, nmeas, ncon, blocks, omega, synth = {"p325": p325, "paper": paper}[name]()
            for fn in ("ours", "dkpy"):
                r = (ours(P, nmeas, ncon, blocks, omega, synth, args.max_iter) if fn == "ours"
                     else dkpy_run(P, nmeas, ncon, blocks, omega, args.max_iter, tmp, args.dkpy_timeout))
                r["case"] = name
                rows.append(r)
                print(json.dumps({k: v for k, v in r.items()}, default=float), flush=True)
    load1 = os.getloadavg()[0]
    cmd = "python benchmarks/bench_dk.py" + f" --max-iter {args.max_iter}" + " --write"
    L = ["## D-K iteration vs dkpy, in one run\n",
         f"Command: `{cmd}` ({started}, {platform.machine()}, {os.cpu_count()} CPUs; load average {load0:.2f} "
         f"before, {load1:.2f} after).\n",
         "Both tools single-threaded (OMP/OPENBLAS threads = 1), one after the other in the same run; CPU s is "
         "`time.process_time()` around each tool's D-K call. μ columns: each controller re-verified here "
         "(closed-loop poles, then `mu_bounds` upper and certified lower bound on the unscaled loop, D-K grid "
         f"plus adaptive refinement). At most {args.max_iter} K steps each. p325: 61 frequencies 1e-3..1e3, "
         "structure [(1,1),(1,1),(2,2)], S&P (2006, §8.12.4) report μ = 1.02 after three iterations. Paper: "
         "structure of `designs/zhang2005.toml`, the default D-K grid of the plant.\n",
         "| case | tool | μ upper | μ lower | K order | CPU s | K steps | stable (max Re pole) | notes |",
         "|---|---|---:|---:|---:|---:|---:|---|---|"]
    for r in rows:
        lo = f"{r['mu_lower']:.4f}" if np.isfinite(r["mu_lower"]) else "—"
        L.append(f"| {r['case']} | {r['tool']} | {r['mu']:.4f} | {lo} | {r['order']} | {r['cpu']:.1f} | "
                 f"{r['iterations']} | {r['stable']} ({r['max_real_pole']:.3g}) | {r['note']} |")
    text = "\n".join(L) + "\n"
    print(text)
    if args.write:
        atomic_write_text(OUT, text)


if __name__ == "__main__":
    main()
