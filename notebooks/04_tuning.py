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
# # 04 — Tuning e1, e2, t_p over simulated plant-parameter jumps
#
# A small tuning batch on a local Dask cluster (2 worker processes): seeded training and
# held-out scenario sets with jumps in (a1, a2, b), candidates evaluated as resumable batch
# tasks through the exact shared simulator, the paper's values against the best candidate
# on the held-out set, the cost landscape and before/after time histories.
#
# `WORKBENCH_NB_SIZE=small` (the test suite) uses a handful of short scenarios; the full
# size is what `python -m workbench.tune designs/zhang2005.toml --out DIR` runs.

# %%
import json
import os
import tempfile
from pathlib import Path

from IPython.display import Image, display

from workbench.tune.job import run_job

SMALL = os.environ.get("WORKBENCH_NB_SIZE", "full") == "small"
ROOT = Path.cwd() if (Path.cwd() / "designs").exists() else Path.cwd().parent
work = Path(tempfile.mkdtemp(prefix="wb_tune_"))
size = dict(train=4, validate=4, candidates=4, duration_s=2.0) if SMALL else dict(train=32, validate=64, candidates=24, duration_s=4.0)
design_file = work / "zhang2005_tuning.toml"
design_file.write_text((ROOT / "designs" / "zhang2005.toml").read_text() + f"""
[tuning]
seed = 1
train = {size['train']}
validate = {size['validate']}
candidates = {size['candidates']}
duration_s = {size['duration_s']}
jump_time_s = [0.5, {size['duration_s'] - 1.0}]
""")

# %% [markdown]
# ## Run the batch (interrupt and re-run: finished tasks are not recomputed)

# %%
out = work / "job"
# the casadi/IPOPT relaxed optimiser (minutes per start) runs at full size only
report = run_job(design_file, out, scheduler=None, n_workers=2, progress=False, relaxed=not SMALL)
print("optimizer:", report["optimizer"])
print(json.dumps({k: report[k] for k in ("paper", "tuned", "improvement", "tasks_total", "tasks_computed_this_run")},
                 indent=1, default=str)[:2000])
assert report["tasks_computed_this_run"] == report["tasks_total"]
assert report["tuned"]["e1"] < report["tuned"]["e2"]

# %% [markdown]
# ## Resume: the same command again computes nothing and gives the same numbers

# %%
again = run_job(design_file, out, scheduler=None, n_workers=2, progress=False, relaxed=not SMALL)
assert again["tasks_computed_this_run"] == 0
assert again["paper"]["mean_cost"] == report["paper"]["mean_cost"]
assert again["tuned"]["mean_cost"] == report["tuned"]["mean_cost"]

# %% [markdown]
# ## Cost landscape and before/after

# %%
for png in ("cost_landscape.png", "time_histories.png"):
    if (out / png).exists():
        display(Image(filename=str(out / png)))
print("tuned design file:", out / "tuned_design.toml")
