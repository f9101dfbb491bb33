"""Re-run hinfsyn_lmi on named COMPleib problems and print the verified
gamma against reference_gamma_upper (a quick check after a change; the full
side-by-side comparison with the peers is bench_hinf.py).

    python benchmarks/bench_hinf_subset.py AC7 NN3 NN7 NN6 HE1 NN17 PAS AC1 UWV
"""
import json, time, sys
import numpy as np, control
from pathlib import Path
from workbench.problems.compleib import COMPLEIB_DIR, load_problem
from workbench.synthesis.strategy import hinfsyn_lmi
root=COMPLEIB_DIR
ref={e['name']:e for e in json.load(open(root/'reference.json'))}
names=sys.argv[1:]
for n in names:
    P, ny, nu = load_problem(root / f'{n}.json')
    t=time.time(); r=hinfsyn_lmi(P, ny, nu)
    print(n, r.status, r.ok, f"{r.gamma:.5g}", f"ratio {r.gamma/ref[n]['reference_gamma_upper']:.4f}", f"{time.time()-t:.1f}s", flush=True)
