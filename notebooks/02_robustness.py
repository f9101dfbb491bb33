# ---
# jupyter:
#   jupytext:
#     formats: py:percent
#     text_representation:
#       extension: .py
#       format_name: percent
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # 02 — Robustness: μ bounds, margins and D-K iteration
#
# The paper accepts its H∞ controller because "a maximum μ value at 0.994 … means robust
# performance can be guaranteed". Here the same check in Python: certified upper *and*
# lower bounds of μ on an adaptive frequency grid, robust stability and performance
# margins, the disk margin at the plant input, and μ-synthesis by D-K iteration.
#
# `WORKBENCH_NB_SIZE=small` (the test suite) limits D-K to two iterations.

# %%
import os
from pathlib import Path

import control
import matplotlib.pyplot as plt
import numpy as np

from workbench.analysis.plots import PAPER_MU_PEAK, plot_mu
from workbench.analysis.report import plant_input_loop
from workbench.design.model import load
from workbench.synthesis.strategy import hinfsyn_lmi
from workbench.plant import NCON, NMEAS, PERFORMANCE_COLS, PERFORMANCE_ROWS, UNCERTAINTY_COLS, UNCERTAINTY_ROWS, generalized_plant
from workbench.analysis.margins import loop_margins, robust_report
from workbench.analysis.dk import dk_iteration
from workbench.analysis.mu import mu_bounds
from workbench.lti.norms import lft_lower

SMALL = os.environ.get("WORKBENCH_NB_SIZE", "full") == "small"
# the repository root: found from this file when run as a script (any working folder), from the
# kernel's working folder (the repository or notebooks/) in Jupyter, where __file__ is not defined
HERE = Path(__file__).resolve().parent if "__file__" in globals() else Path.cwd()
ROOT = HERE if (HERE / "designs").exists() else HERE.parent
design = load(ROOT / "designs" / "zhang2005.toml")
P = generalized_plant(design)
hinf = hinfsyn_lmi(P, NMEAS, NCON)
N = lft_lower(P, hinf.K, NMEAS, NCON)     # rows [z, e1, e2], columns [w, d1..d4]
print("structure (mussv form):", design.uncertainty_structure, "| N is", N.noutputs, "x", N.ninputs)

# %% [markdown]
# ## μ over frequency: upper bound, certified lower bound, the paper's 0.994

# %%
mu = mu_bounds(N, list(design.uncertainty_structure))
print(f"μ peak: upper {mu.peak_upper:.6f}, lower {mu.peak_lower:.6f} at {mu.peak_omega:.3g} rad/s; "
      f"{len(mu.omega)} grid points after {mu.n_refinements} refinements; status {mu.status}")
assert np.all(mu.upper >= mu.lower)
assert mu.peak_gap < 1e-3                   # two blocks: the D-scaled bound is exact
assert mu.peak_upper <= hinf.gamma * (1 + 1e-6)
assert 0.98 < mu.peak_upper < 1.0           # robust performance holds, close to the paper's 0.994
ax = plot_mu({"H∞ controller": mu})

# %% [markdown]
# ## Robust stability, robust performance, nominal performance

# %%
rr = robust_report(N, list(design.uncertainty_structure), list(PERFORMANCE_ROWS), list(PERFORMANCE_COLS),
                   list(UNCERTAINTY_ROWS), list(UNCERTAINTY_COLS))
print(f"nominal performance peak σ̄ = {rr.nominal_performance_peak:.4f}")
print(f"robust stability: μ_RS peak {rr.robust_stability.peak_upper:.4f} -> stable for all |Δ| < {rr.stability_margin:.3f}"
      f" (peak at {rr.stability_margin_omega:.3g} rad/s)")
print(f"robust performance μ_RP peak {rr.rp_peak:.4f}")
assert rr.stability_margin > 1 and rr.rp_peak < 1

# %% [markdown]
# The peaks above bound μ at the grid's points. Between them a constant D-scaling of an end
# point and the Hamiltonian of the scaled loop prove σ̄(D M D⁻¹) < β on the whole interval
# (`certify_intervals`), so these bounds hold on every frequency of [0, ∞), as MATLAB's
# `robstab` states its margins:

# %%
cs, cp = rr.stability_certificate, rr.performance_certificate
print(f"certified on [{cs.omega_from:g}, inf): μ_RS ≤ {cs.bound:.5f} (stability margin ≥ {cs.margin:.4f}), "
      f"μ_RP ≤ {cp.bound:.5f}; {cp.n_intervals} intervals, {cp.n_splits} split, {cp.n_raised} raised")
assert cs.ok and cp.ok and cs.margin > 1 and cp.bound < 1
assert rr.rp_peak <= cp.bound <= rr.rp_peak * (1 + 1e-3) + 1e-12

# %% [markdown]
# ## Loop margins at the plant input (L = −K_y1 G_nom)

# %%
L = plant_input_loop(design, hinf.K)
lm = loop_margins(L)
print(f"disk margin α = {lm.disk.alpha:.4f}: ±{lm.disk.gain_margin_db:.2f} dB and ±{lm.disk.phase_margin_deg:.1f}° simultaneously")
print("python-control disk_margins:", lm.crosscheck)
assert abs(lm.disk.alpha - lm.crosscheck["alpha"]) <= 1e-3 * lm.disk.alpha

# %% [markdown]
# ## μ-synthesis by D-K iteration

# %%
# SMALL (the test suite) runs the first K step only; the full notebook runs up to 6 (LMI K
# steps on the 24-state D-scaled plant throughout, ~40 s CPU for the whole iteration,
# benchmarks/results/dk.md).
dk = dk_iteration(P, NMEAS, NCON, list(design.uncertainty_structure), max_iter=1 if SMALL else 6)
for it in dk.iterations:
    print(f"iteration {it.index}: μ peak {it.mu_peak:.4f} (lower {it.mu_peak_lower:.4f}), "
          f"controller order {it.controller_order}, D fit orders {it.fit_orders}, {it.synthesis_status}")
print(f"H∞ controller μ peak {mu.peak_upper:.4f}  vs  D-K μ peak {dk.mu_peak:.4f}  (paper {PAPER_MU_PEAK})")
assert dk.mu_peak <= mu.peak_upper * (1 + 1e-3)   # D-K never makes μ worse than its first K step
