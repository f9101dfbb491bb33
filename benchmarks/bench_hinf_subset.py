"""Re-run hinfsyn_lmi on named COMPleib problems and print the verified
gamma against reference_gamma_upper (a quick check after a change; the full
side-by-side comparison with the peers is bench_hinf.py).

    python benchmarks/bench_hinf_subset.py AC7 NN3 NN7 NN6 HE1 NN17 PAS AC1 UWV
"""
import json, time, sys
import numpy as np, control
from pathlib import Path
from workbench.hinf import hinfsyn_lmi
root=Path(__file__).resolve().parents[2] / 'shared' / 'benchmarks' / 'compleib'
ref={e['name']:e for e in json.load(open(root/'reference.json'))}
names=sys.argv[1:]
for n in names:
    d=json.load(open(root/f'{n}.json'))
    M=lambda k: np.array(d[k],float).reshape(d['shapes'][k]) if d[k] else np.zeros(d['shapes'][k])
    A,B1,B2,C1,C2,D11,D12,D21=(M(k) for k in ('A','B1','B2','C1','C2','D11','D12','D21'))
    P=control.ss(A,np.hstack([B1,B2]),np.vstack([C1,C2]),np.block([[D11,D12],[D21,np.zeros((C2.shape[0],B2.shape[1]))]]))
    t=time.time(); r=hinfsyn_lmi(P,C2.shape[0],B2.shape[1])
    print(n, r.status, r.ok, f"{r.gamma:.5g}", f"ratio {r.gamma/ref[n]['reference_gamma_upper']:.4f}", f"{time.time()-t:.1f}s", flush=True)
