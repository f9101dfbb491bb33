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
# # 05 — Does the hybrid earn its place? Four loops on the same jumps
#
# The paper's promise: the robustness of H∞ and, once the estimator has converged, the
# performance of the MRAC. This notebook puts the hybrid against its own H∞ half on the *same*
# scenarios, paired, the way an isolation engineer would judge it:
#
# * **H∞ alone** — the synthesized controller, never switched;
# * **MRAC alone** — LSE + RST from the first step (the paper's Sec. 4 warning: poor transients);
# * **hybrid, paper's scheme** — `designs/zhang2005.toml`: window-end supervisor (Eq. 19,
#   Fig. 10), the paper's r1(t0) e^(−λ(t−t0)) hand-over in both directions;
# * **hybrid, recommended** — `designs/zhang2005_recommended.toml`: the estimates projected onto
#   the plant box, immediate fallback inside a window, the performance monitor, and no RST
#   re-solve applied while the estimate is still moving fast after a jump.
#
# Isolation is the acceleration RMS ratio ‖ẍ‖/‖z̈‖ over the scenario's metric window; every
# loop's ratio is divided by H∞ alone's on the same scenario (below 1: better than H∞).
# `WORKBENCH_NB_SIZE=small` (the test suite) uses 8 held-out scenarios of 14 s instead of 64 of 20 s.

# %%
import os
from dataclasses import replace
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from workbench.design.model import load
from workbench.design.tuning import tuning_spec
from workbench.pipeline import run
from workbench.sim import Scenario, simulate_batch
from workbench.tune import scenarios as S
from workbench.tune.objective import dominant_frequency_hz
from workbench.tune.statistics import geometric_mean

SMALL = os.environ.get("WORKBENCH_NB_SIZE", "full") == "small"
HERE = Path(__file__).resolve().parent if "__file__" in globals() else Path.cwd()
ROOT = HERE if (HERE / "designs").exists() else HERE.parent
paper = load(ROOT / "designs" / "zhang2005.toml")
recommended = load(ROOT / "designs" / "zhang2005_recommended.toml")
# the supervisor / estimator options do not enter the H∞ problem: one controller serves all four loops
K = run(paper, riccati=False, analysis=False, validate=False).K_implementable
LOOPS = {"H∞ alone": (paper, "hinf"), "MRAC alone": (paper, "mrac"),
         "hybrid, paper": (paper, "hybrid"), "hybrid, recommended": (recommended, "hybrid")}

# %% [markdown]
# ## Held-out jump scenarios, 20 s long (14 s in the test suite)
#
# The held-out stream of the tuning job (`[tuning]`, seed, split `validate`), regenerated with
# 20 s of simulated time and the jumps in the first 6 s, so that 14–19 s of the converged
# MRAC count — a 4 s scenario measures only the transient after a jump. Every jump stays inside
# the plant box (0.6–1.4 × the nominal a1, a2, b).

# %%
N, DURATION = (8, 14.0) if SMALL else (64, 20.0)
tspec = replace(tuning_spec(paper), duration_s=DURATION, jump_time_s=(1.0, 6.0), outside_share=0.0)
specs = [S.generate(tspec, paper.plant, tspec.seed, "validate", i) for i in range(N)]
env = paper.extra.get("environment")
scenarios = [Scenario.from_spec(sc, env) for sc in specs]


# the tuning objective's own definition (sine, largest multisine component, centre of a random band)
f_dom = np.array([dominant_frequency_hz(sc.disturbance) for sc in specs])
results = {}
for name, (design, mode) in LOOPS.items():
    out = []
    for i in range(0, N, 16):
        out += simulate_batch(design, scenarios[i:i + 16], controller=K, mode=mode, bumpless=True, backend="compiled")
    results[name] = out
rms = {name: np.array([r.metrics["rms_ratio"] if r.ok else np.nan for r in out]) for name, out in results.items()}
ratio = {name: rms[name] / rms["H∞ alone"] for name in LOOPS}
diverged = {name: sum(not r.ok for r in out) for name, out in results.items()}


def gmean(x):
    """Geometric mean of the runs that did not diverge (those are counted apart)."""
    return geometric_mean(x[np.isfinite(x)])


low = f_dom < 8.0
print(f"{N} scenarios × {DURATION:g} s; {low.sum()} below 8 Hz, {(~low).sum()} above")
print(f"{'loop':<22}{'diverged':>9}{'geo-mean':>10}{'< 8 Hz':>9}{'> 8 Hz':>9}{'worst':>9}")
for name in LOOPS:
    r = ratio[name]
    print(f"{name:<22}{diverged[name]:>9}{gmean(r):>10.3f}{gmean(r[low]):>9.3f}{gmean(r[~low]):>9.3f}"
          f"{np.nanmax(r):>9.3f}")

# %% [markdown]
# ## The distribution, paired
#
# Each point is one scenario: its isolation relative to H∞ alone. The MRAC alone is the paper's
# warning made visible; the paper's hybrid inherits some of it after jumps; the recommended
# hybrid sits at or below 1 (it falls back to H∞ where the MRAC would not win).

# %%
fig, ax = plt.subplots(figsize=(8, 4))
names = [n for n in LOOPS if n != "H∞ alone"]
for k, name in enumerate(names):
    r = ratio[name]
    jitter = np.linspace(-0.15, 0.15, len(r))
    ax.scatter(k + jitter, r, s=14, c=np.where(low, "tab:blue", "tab:orange"))
ax.axhline(1.0, color="k", lw=0.8)
ax.set_yscale("log")
ax.set_xticks(range(len(names)), names)
ax.set_ylabel("isolation / isolation of H∞ alone")
ax.set_title("held-out jump scenarios (blue: below 8 Hz, orange: above)")
fig.tight_layout()

# %% [markdown]
# ## One jump, four loops
#
# The scenario where the paper's hybrid loses most against H∞ alone, as time histories: the
# isolated-mass acceleration, the valve voltage and which controller is active (σ = 1: MRAC).

# %%
worst = int(np.nanargmax(ratio["hybrid, paper"]))
print(f"scenario {worst}: dominant {f_dom[worst]:.1f} Hz, jumps at "
      f"{[round(j.time_s, 2) for j in specs[worst].jumps]} s; ratios "
      + ", ".join(f"{n}: {ratio[n][worst]:.2f}" for n in LOOPS))
fig, axes = plt.subplots(3, 1, figsize=(9, 7), sharex=True)
colors = dict(zip(LOOPS, ["tab:blue", "tab:orange", "tab:green", "tab:red"]))
for name in LOOPS:
    r = results[name][worst]
    axes[0].plot(r.t, r.series["xdd"], lw=0.7, color=colors[name], label=name)
    axes[1].plot(r.t, r.series["u"], lw=0.7, color=colors[name], label=name)
    if name.startswith("hybrid"):
        axes[2].plot(r.t, r.series["sigma"], lw=1.0, color=colors[name], label=name)
for j in specs[worst].jumps:
    for ax in axes:
        ax.axvline(j.time_s, color="grey", lw=0.6, ls="--")
axes[0].set_ylabel("ẍ isolated [m/s²]")
axes[1].set_ylabel("u [V]")
axes[2].set_ylabel("σ (1: MRAC)")
axes[2].set_xlabel("t [s]")
axes[0].legend(fontsize=7, ncol=2)
fig.tight_layout()

# %% [markdown]
# ## What the notebook asserts
#
# The hand-over fix and the supervisor options are what make the hybrid safe: neither hybrid
# diverges where H∞ alone does not, and the recommended hybrid is never far behind H∞ alone
# on any scenario and better than the paper's scheme on the geometric mean.

# %%
assert diverged["H∞ alone"] == 0
assert diverged["hybrid, paper"] == 0, "the paper's scheme with the exponential hand-over must not diverge"
assert diverged["hybrid, recommended"] == 0
assert gmean(ratio["hybrid, recommended"]) <= gmean(ratio["hybrid, paper"])
assert np.nanmax(ratio["hybrid, recommended"]) < 1.2
