"""μ-synthesis with a real parameter: complex-cover D-K against D,G-K, and dkpy, in one run.

Cases: the Barros–Fekri–Athans spring-mass-damper of MATLAB's example "Control of a
spring-mass-damper system using mixed-mu synthesis" (``designs/barros_mixed_mu.toml``: real
stiffness k1 ∈ [1.2, 2.8], complex unmodelled actuator dynamics, 2×2 performance block) and the
two-mass spring (``designs/two_mass_spring.toml``: real stiffness k ∈ [0.8, 1.2], 2×2
performance block). For each:

* complex-cover D-K: :func:`workbench.analysis.dk.dk_iteration` on the structure with the
  stiffness taken as a complex scalar (what complex μ-synthesis, MATLAB's complex-μ design, sees);
* D,G-K: :func:`workbench.analysis.dgk.dgk_iteration` on the real structure.

Every controller is judged here on the unscaled loop of the design's own plant: mixed μ upper
and certified lower bound (adaptive grid) and the bound proved on every frequency
(``certify_intervals``); closed-loop eigenvalues at 201 stiffness values over the whole range,
each plant rebuilt from the design file with the stiffness substituted (not through the
pulled-out channel); the exact real robust-stability margin of the stiffness channel
(``real_stability_margin``); the worst-case gain over the stiffness range and the unmodelled
block (``worst_case_gain``: attained by explicit perturbations). dkpy 0.1.9 is asked for the
same real-block D-K (``RealDiagonalBlock``) in a subprocess and its answer recorded.

    OMP_NUM_THREADS=1 python benchmarks/bench_dgk.py [--out benchmarks/results/dgk.md] [--case two-mass]

``--case`` (repeatable; a case's design-file stem or a word of its label, e.g. ``two-mass``,
``barros``) runs only those cases; the rows and notes of the cases not run are kept from the
existing output file, so one file holds every case, each case's notes naming the commit that made it.
"""

from __future__ import annotations

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_v] = "1"

import argparse  # noqa: E402
import datetime  # noqa: E402
import json  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
import warnings  # noqa: E402
from pathlib import Path  # noqa: E402

import control  # noqa: E402
import numpy as np  # noqa: E402

from workbench.analysis.dgk import complex_cover, dgk_iteration  # noqa: E402
from workbench.analysis.blocks import as_block_structure  # noqa: E402
from workbench.analysis.dk import dk_iteration  # noqa: E402
from workbench.analysis.mu import mu_bounds  # noqa: E402
from workbench.analysis.mu_interval import certify_intervals  # noqa: E402
from workbench.analysis.real_margin import real_stability_margin  # noqa: E402
from workbench.analysis.worst_case_gain import worst_case_gain  # noqa: E402
from workbench.artefacts import atomic_write_text  # noqa: E402
from workbench.design.model import load  # noqa: E402
from workbench.lti.norms import lft_lower  # noqa: E402
from workbench.problem import problem  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
#: (label, design, stiffness parameter, D,G-K steps). Barros: up to twenty steps (~27 s CPU each: the K
#: steps are the central controllers of the D,G-scaled 34-state plant). From the complex-cover
#: controller at 1.1026 the steps gain 0.3-1.4 % each and cross 1 at the thirteenth; the fourth
#: session's start (1.1041, another K-step route) gave steps of 0.6-1.6 % and 0.969 after eight.
CASES = [("Barros (MATLAB mixed-μ example)", "barros_mixed_mu.toml", "k1", 20),
         ("two-mass spring", "two_mass_spring.toml", "k", 4)]
#: MATLAB's published verdicts for the Barros problem (the example's text)
PUBLISHED = {"complex": "μ > 1 (fails), worst-case gain 2.2", "mixed": "μ < 1 (passes), worst-case gain 0.88"}

DKPY = r"""
import json, sys, numpy as np, control, dkpy
z = np.load(sys.argv[1])
P = control.ss(z["A"], z["B"], z["C"], z["D"])
blocks = []
for r, c in z["blocks"]:
    blocks.append(dkpy.RealDiagonalBlock(1) if r < 0 else dkpy.ComplexFullBlock(int(r), int(c)))
dk = dkpy.DkIterAutoOrder(controller_synthesis=dkpy.HinfSynSlicot(),
                          structured_singular_value=dkpy.SsvLmiBisection(n_jobs=None),
                          d_scale_fit=dkpy.DScaleFitSlicot(), max_mu=1, max_mu_fit_error=1e-2,
                          max_iterations=3, max_fit_order=4)
try:
    dk.synthesize(P, int(z["nmeas"]), int(z["ncon"]), z["omega"], blocks)
    out = {"result": "returned a controller"}
except BaseException as exc:
    out = {"result": f"{type(exc).__name__}: {str(exc)[:160]}"}
json.dump(out, open(sys.argv[2], "w"))
"""


def dkpy_real(P, blocks, omega, tmp):
    f = os.path.join(tmp, "real.npz")
    Pss = control.ss(P)
    np.savez(f, A=Pss.A, B=Pss.B, C=Pss.C, D=Pss.D, blocks=np.array(blocks), nmeas=1, ncon=1, omega=omega)
    try:
        subprocess.run([sys.executable, "-c", DKPY, f, f + ".json"], check=True, timeout=900, env=dict(os.environ))
        return json.load(open(f + ".json"))["result"]
    except (subprocess.TimeoutExpired, subprocess.CalledProcessError) as exc:
        return f"subprocess: {exc}"


def judge(design, prob, K, blocks, pname):
    """Mixed μ (adaptive grid, certified), the stiffness sweep, the real margin, the worst-case gain."""
    N = lft_lower(prob.P, K, prob.nmeas, prob.ncon)
    mu = mu_bounds(N, blocks)
    cert = certify_intervals(N, blocks, mu)
    spec = next(q for q in design.general.parameters if q.name == pname)
    grid = np.linspace(spec.lo, spec.hi, 201)
    worst = -np.inf
    for v in grid:
        pk = problem(design, parameters={pname: float(v)})
        Nk = lft_lower(pk.P, K, pk.nmeas, pk.ncon)
        worst = max(worst, float(np.linalg.eigvals(np.asarray(Nk.A)).real.max()))
    bs = as_block_structure(blocks)
    ir = [i for i, b in enumerate(bs.blocks) if b.kind == "real"][0]
    ch = bs.m_row_slices()[ir].start
    rm = real_stability_margin(N[ch, ch], [(-1, 0)])
    unc = [b.mussv() for b in bs.blocks[:-1]]
    wc = worst_case_gain(N, unc, omega=np.logspace(-3, 4, 400))
    return dict(mu=mu, cert=cert, max_re=worst, margin=rm, wc=wc, order=int(K.nstates))


def _selected(cases, wanted):
    """The cases named by ``--case`` (design-file stem, or a word of the label; all when none)."""
    if not wanted:
        return list(cases)
    out = []
    for w in wanted:
        key = w.lower().replace("_", "-")
        hit = [c for c in cases if key in c[1].lower().replace("_", "-") or key in c[0].lower()]
        if not hit:
            raise SystemExit(f"--case {w!r}: no case matches (cases: {', '.join(c[1] for c in cases)})")
        out += [c for c in hit if c not in out]
    return out


def _kept(path: Path, label: str):
    """The table rows and notes of ``label`` in an earlier output file (kept when it is not rerun)."""
    if not path.exists():
        return [], []
    text = path.read_text().splitlines()
    return ([ln for ln in text if ln.startswith(f"| {label} |")],
            [ln for ln in text if ln.startswith(f"- {label}:")])


def _commit() -> str:
    """The checkout's commit, marked when the package has uncommitted changes (a row's provenance)."""
    try:
        head = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"], capture_output=True,
                              text=True, check=True).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(ROOT), "status", "--porcelain", "workbench"],
                               capture_output=True, text=True, check=True).stdout.strip()
        return f"commit {head}" + (" with uncommitted changes under workbench/" if dirty else "")
    except (OSError, subprocess.CalledProcessError):
        return "an unknown commit"


HEADER = ("| case | controller | mixed μ upper / lower | certified on [0, ∞) | complex-cover μ | order | "
          "max Re λ over range | real margin | worst-case gain (ω, δ of the stiffness) | CPU s (D,G-K: its "
          "steps after the start) |")
INTRO = ["# μ-synthesis with a real parameter: complex-cover D-K vs D,G-K (and dkpy)", "",
         "Made by `OMP_NUM_THREADS=1 python benchmarks/bench_dgk.py` (every case; `--case NAME` reruns one and "
         "keeps the other cases' rows). Each case's command, commit and load average at its start are the "
         "first note of that case below the table; CPU seconds, `time.process_time()`.", "",
         "Mixed μ: upper / certified lower peak on the adaptive grid, and the upper bound proved on every "
         "frequency of [0, ∞) (`certify_intervals`). Stiffness sweep: max Re λ of the closed loop at 201 "
         "values over the whole range, each plant rebuilt from the design file. Real margin: exact, of the "
         "stiffness channel alone (> 1: stable over the range). Worst-case gain: the largest peak gain "
         "attained by an explicit stiffness value and unmodelled Δ (a lower bound, exact to the grids; "
         "≤ μ when μ ≤ 1).", ""]


#: What changed between runs (by hand: a run cannot know why its numbers differ from an older one).
HISTORY = [
    "- two-mass spring, 24 Dec: the complex-cover D-K takes 1 s CPU (18 s at commit 3b8d057; at f0f9e50 "
    "more than 500 s, stuck in the SB10AD fallback of its second K step): its first D-scaled plant keeps "
    "the rigid-body double pole at s = 0, where scipy's ARE solver returned a non-solution that the γ "
    "test took for a solution (the central controller came out at γ 28.6 against 0.946) and the Parrott "
    "value next to the pole read 111 (a 'certified' lower bound above the verified γ); both are fixed "
    "(the γ test's residual check, the Parrott value checked against the verified γ). The D,G-K's mixed μ is 0.8702 where it was 0.8331: its K steps are now the DGKF "
    "central controllers (the default route), whose loops have a higher mixed μ than the LMI "
    "controllers' at the same scaled-plant γ: with `synth_options={'central': False}` the first two "
    "steps give 0.8920, 0.8714 (central: 0.9081, 0.8882; 3b8d057: 0.9020, 0.8729). Both controllers "
    "kept a closed-loop pole within 1e-6 of the axis over the whole range (max Re λ −7.6e-9 central, "
    "−3.0e-7 LMI, before the merge; −9.3e-6 after it; the complex-cover controller's −5.9e-5): stable, "
    "but barely.",
]


def _document(per_case) -> str:
    """The whole file: every case's rows in CASES order, then every case's notes."""
    rows = [r for label, *_ in CASES for r in per_case.get(label, ([], []))[0]]
    notes = [n for label, *_ in CASES for n in per_case.get(label, ([], []))[1]]
    return "\n".join(INTRO + [HEADER, "| --- " * 10 + "|"] + rows + [
        "", "Published (Barros, Fekri & Athans 2005; MATLAB's example): complex-μ design "
        f"{PUBLISHED['complex']}; mixed-μ design {PUBLISHED['mixed']}.", ""] + notes + ["", "History:", ""]
        + HISTORY + [""])


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "dgk.md"))
    ap.add_argument("--max-iter", type=int, default=None,
                    help="D,G-K steps after the complex-cover start (default: each case's own)")
    ap.add_argument("--case", action="append", default=[],
                    help="run only this case (repeatable: a design-file stem or a word of the label); "
                         "the other cases' rows and notes are kept from --out")
    args = ap.parse_args(argv)
    warnings.filterwarnings("ignore")
    out = Path(args.out)
    run = _selected(CASES, args.case)
    per_case = {label: _kept(out, label) for label, *_ in CASES if all(label != r[0] for r in run)}
    cmd = ("OMP_NUM_THREADS=1 python benchmarks/bench_dgk.py" + "".join(f" --case {c}" for c in args.case)
           + (f" --max-iter {args.max_iter}" if args.max_iter else ""))
    with tempfile.TemporaryDirectory() as tmp:
        for label, fname, pname, steps in run:
            stamp = f"{datetime.datetime.now(datetime.timezone.utc):%Y-%m-%d %H:%M} UTC"
            load_avg = " ".join(f"{x:.2f}" for x in os.getloadavg())
            rows = []
            notes = [f"- {label}: made by `{cmd}` at {_commit()}, {stamp} (load average at start {load_avg})."]
            design = load(ROOT / "designs" / fname)
            prob = problem(design)
            blocks = [tuple(b) for b in prob.robust_performance_blocks]
            cover = [b.mussv() for b in complex_cover(as_block_structure(blocks)).blocks]
            c0 = time.process_time()
            dkc = dk_iteration(prob.P, prob.nmeas, prob.ncon, cover, max_iter=6, final_adaptive=False)
            t_c = time.process_time() - c0
            c0 = time.process_time()
            # D,G-K from the complex-cover D-K controller (its CPU time is the D,G steps only)
            dg = dgk_iteration(prob.P, prob.nmeas, prob.ncon, blocks, max_iter=args.max_iter or steps, start=dkc)
            t_g = time.process_time() - c0
            real_idx = [i for i, b in enumerate(as_block_structure(blocks).blocks) if b.kind == "real"][0]
            for name, K, t in (("complex-cover D-K", dkc.K, t_c), ("D,G-K", dg.K, t_g)):
                j = judge(design, prob, K, blocks, pname)
                cov_mu = mu_bounds(lft_lower(prob.P, K, prob.nmeas, prob.ncon), cover).peak_upper
                wc = j["wc"]
                dval = float(wc.delta[real_idx].real)
                cert = f"{j['cert'].bound:.4f}" if j["cert"].ok else f"not certified ({j['cert'].status})"
                rows.append(f"| {label} | {name} | {j['mu'].peak_upper:.4f} / {j['mu'].peak_lower:.4f} | {cert} | "
                            f"{cov_mu:.4f} | {j['order']} | {j['max_re']:.3g} | {j['margin'].margin:.3f} | "
                            f"{wc.gain:.3f} ({wc.omega:.3g} rad/s, δ_{pname} = {dval:+.3f}) | {t:.0f} |")
                print(rows[-1], flush=True)
            its = "; ".join(f"step {it.index}: μ {it.mu_peak:.4f}{' accepted' if it.accepted else ''}"
                            for it in dg.iterations)
            notes.append(f"- {label}: D,G-K started from the complex-cover D-K chosen by mixed μ "
                         f"({dg.cover_mu_peak:.4f} on the final grid); {its}; status {dg.status}.")
            dkpy_res = dkpy_real(prob.P, blocks, dkc.mu.omega, tmp)
            notes.append(f"- {label}: dkpy 0.1.9 `DkIterAutoOrder` with `RealDiagonalBlock(1)` for the stiffness: "
                         f"{dkpy_res}")
            print(notes[-2], "\n", notes[-1], flush=True)
            per_case[label] = (rows, notes)
            # the file after each case (a long run that is stopped keeps what it measured)
            atomic_write_text(out, _document(per_case))
    print(_document(per_case))


if __name__ == "__main__":
    main()
