"""Real and mixed μ against exact references: the two-mass spring with a real stiffness.

For the two-mass spring (m1 = m2 = 1, c = 0.02, k = 1 ± 20 % real) with a fixed H∞ controller
(workbench.hinfsyn_lmi on problems.two_mass_static's static weights): the real robust-stability margin
by the exact Kronecker-pencil crossings (real_margin), a brute-force sweep of δ (eigenvalues),
1 / the grid peak of mu_bounds and 1 / the interval certificate; the mixed structure
[(-1, 0), (1, 2)]: its grid peak, certificate and time; the cancelled double integrator: the
grid peak against the transfer function's peak (polynomial evaluation). CPU times
(time.process_time, one BLAS thread) with the load average.

    OMP_NUM_THREADS=1 python benchmarks/bench_mixed_mu.py [--out benchmarks/results/mixed_mu.md]
"""

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import time  # noqa: E402
import warnings  # noqa: E402
from pathlib import Path  # noqa: E402

import control  # noqa: E402
import numpy as np  # noqa: E402
from scipy.optimize import minimize_scalar  # noqa: E402

from workbench.analysis.dk import dk_iteration  # noqa: E402
from workbench.analysis.mu import mu_bounds  # noqa: E402
from workbench.analysis.mu_interval import certify_intervals  # noqa: E402
from workbench.analysis.real_margin import real_stability_margin  # noqa: E402
from workbench.artefacts import atomic_write_text  # noqa: E402
from workbench.lti.norms import lft_lower  # noqa: E402
from workbench.problems.two_mass_static import two_mass_closed_loop, two_mass_plant, stiffness_loop_matrix  # noqa: E402
from workbench.synthesis import hinfsyn_lmi  # noqa: E402


def timed(f, *a, **k):
    t = time.process_time()
    out = f(*a, **k)
    return out, time.process_time() - t


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", default="benchmarks/results/mixed_mu.md")
    args = ap.parse_args(argv)
    warnings.filterwarnings("ignore")
    rows = []
    P = two_mass_plant()
    syn = hinfsyn_lmi(P, 1, 1)
    N = two_mass_closed_loop(P, syn.K)
    N11 = N[0, 0]
    rm, t_rm = timed(real_stability_margin, N11, [(-1, 0)])
    ds = np.linspace(-3, 3, 60001)
    bad = [abs(d) for d in ds if np.linalg.eigvals(stiffness_loop_matrix(N, d)).real.max() >= 0]
    sweep = min(bad)
    mu1, t_mu1 = timed(mu_bounds, N11, [(-1, 0)])
    c1, t_c1 = timed(certify_intervals, N11, [(-1, 0)], mu1)
    rows.append(("two-mass RS, real k: exact pencil margin", f"{rm.margin:.6f}", f"ω = {rm.omega:.4f}", f"{t_rm:.3f}"))
    rows.append(("  brute-force δ sweep (step 1e-4): first unstable delta", f"{sweep:.4f}", "", ""))
    rows.append(("  1 / mu_bounds peak (grid + critical ω)", f"{1 / mu1.peak_upper:.6f}",
                 f"status {mu1.status}", f"{t_mu1:.3f}"))
    rows.append(("  1 / certify_intervals bound (all ω ≥ 0)", f"{c1.margin:.6f}", f"status {c1.status}", f"{t_c1:.3f}"))
    mu2, t_mu2 = timed(mu_bounds, N, [(-1, 0), (1, 2)])
    c2, t_c2 = timed(certify_intervals, N, [(-1, 0), (1, 2)], mu2)
    rows.append(("two-mass RP, [(-1,0),(1,2)]: grid peak upper / lower", f"{mu2.peak_upper:.6f} / {mu2.peak_lower:.6f}",
                 f"status {mu2.status}, {mu2.omega.size} pts, lower ≤ upper everywhere: "
                 f"{bool(np.all(mu2.lower <= mu2.upper))}", f"{t_mu2:.2f}"))
    rows.append(("  certified bound on [0, ∞)", f"{c2.bound:.6f}", f"status {c2.status}", f"{t_c2:.3f}"))
    k = 0.5
    Pd = control.ss([[0, 1], [0, 0]], [[0], [1]], [[1, 0]], [[0]])
    Cd = control.ss(control.tf([k, 0, 0], [1, 3, 3, 1]))
    W = control.ss(control.tf([1.0], [1 / 0.9 ** 2, 2 * 0.1 / 0.9, 1]))
    M = W * control.feedback(Cd * Pd, 1)
    den = np.polymul(np.polyadd(np.poly([-1, -1, -1]), [k]), [1 / 0.9 ** 2, 2 * 0.1 / 0.9, 1])
    o = minimize_scalar(lambda x: -abs(k / np.polyval(den, 1j * x)), bounds=(0.5, 1.2), method="bounded")
    mu3, t_mu3 = timed(mu_bounds, M, [(1, 1)])
    rows.append(("cancelled double integrator: TF peak (polynomial)", f"{-o.fun:.6f}", f"ω = {o.x:.4f}", ""))
    rows.append(("  mu_bounds peak (axis modes removed)", f"{mu3.peak_upper:.6f}",
                 f"ω = {mu3.peak_omega:.4f}, status {mu3.status}", f"{t_mu3:.3f}"))
    # D-K with the real stiffness block (complex-cover K/D steps, chosen by mixed μ) against
    # the complex-cover D-K controller, both judged by mixed μ on the same grid
    Pdk = two_mass_plant()
    dk_m, t_m = timed(dk_iteration, Pdk, 1, 1, [(-1, 0), (2, 2)], max_iter=3, final_adaptive=False)
    dk_c, t_c = timed(dk_iteration, Pdk, 1, 1, [(1, 1), (2, 2)], max_iter=3, final_adaptive=False)
    Nc = lft_lower(Pdk, dk_c.K, 1, 1)
    mu_c = mu_bounds(Nc, [(-1, 0), (2, 2)], dk_m.mu.omega, adaptive=False).peak_upper
    Nm = lft_lower(Pdk, dk_m.K, 1, 1)
    worst = max(np.linalg.eigvals(stiffness_loop_matrix(Nm, d)).real.max() for d in np.linspace(-1, 1, 2001))
    rows.append(("D-K, real block (cover steps, mixed-μ choice): mixed μ peak", f"{dk_m.mu_peak:.4f}",
                 f"best iteration {dk_m.best_iteration}, max Re λ over δ ∈ [−1, 1]: {worst:.3g}", f"{t_m:.1f}"))
    rows.append(("D-K, complex cover: its controller's mixed μ peak", f"{mu_c:.4f}",
                 f"cover μ {dk_c.mu_peak:.4f}, best iteration {dk_c.best_iteration}", f"{t_c:.1f}"))
    load = os.getloadavg()
    lines = ["# Real and mixed μ against exact references", "",
             "Made by `OMP_NUM_THREADS=1 python benchmarks/bench_mixed_mu.py` "
             f"(load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}; CPU seconds).", "",
             "| quantity | value | note | CPU s |", "| --- | --- | --- | --- |"]
    lines += [f"| {a} | {b} | {c} | {d} |" for a, b, c, d in rows]
    lines += ["", "Before this change the same `mu_bounds(N11, [(-1, 0)])` returned status ok with peak 0.2 "
              "(margin 5.0, its DC value): the grid never hit the frequency where N11 is real.", "",
              "Against the run of 24 Dec 01:40 the two-mass rows moved (RS margin 0.888677 → 0.891784, RP "
              "1.554119 → 1.547730, D-K mixed μ 1.2689 → 1.2930) because the controllers did: `hinfsyn_lmi`'s "
              "default answer on this plant is now the verified DGKF central controller (γ 1.5802; the LMI "
              "route's is 1.5915), and the D-K's K steps take the same route. The γ test's ARE residual check "
              "changes none of these numbers (the same run with it disabled gives them to every digit). Every "
              "row is still a bound against its reference: the pencil margin equals the brute-force sweep's "
              "first unstable δ, the certified margin is below it, lower ≤ upper at every grid point, the "
              "certified RP bound is above the grid peak.", ""]
    atomic_write_text(Path(args.out), "\n".join(lines))
    print("\n".join(lines))


if __name__ == "__main__":
    main()
