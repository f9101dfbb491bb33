"""Simulator speed (issue item 10): single 30 s hybrid run, a batch of
scenarios, and python-control's input_output_response on the same
(plant + saturation + H-inf) loop, side by side in one run.

    OMP_NUM_THREADS=1 /work/venv/bin/python benchmarks/bench_sim.py [--out benchmarks/results/sim.md]

CPU seconds (time.process_time, all threads of this process) are the
"one core" measure; wall seconds are shown too (the machine may be shared).
"""

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import time  # noqa: E402

import control  # noqa: E402
import numpy as np  # noqa: E402

from workbench.design.model import load  # noqa: E402
from workbench.sim import Scenario, simulate  # noqa: E402
from workbench.sim.engine import run_batch  # noqa: E402
from workbench.sim.hinf_ctrl import builtin_controller  # noqa: E402


def timed(fn):
    c0, w0 = time.process_time(), time.perf_counter()
    out = fn()
    return out, time.process_time() - c0, time.perf_counter() - w0


def pc_loop(design, K, T, h):
    """python-control nonlinear I/O closed loop: saturated plant + K, base sine."""
    pl = design.plant
    G = control.ss(control.tf([pl.b], [1, pl.a1, pl.a2, 0]))
    A, B, C = (np.asarray(x) for x in (G.A, G.B, G.C))
    usat = pl.saturation_v

    def upd(t, x, u, params):
        return A @ x + B[:, 0] * np.clip(u[0], -usat, usat)

    def out(t, x, u, params):
        return C @ x

    plant = control.nlsys(upd, out, inputs=["u"], outputs=["x_r"], states=A.shape[0], name="plant")
    Kc = control.ss(K.A, K.B, K.C, K.D, inputs=["x_r", "zdd"], outputs=["u"], name="K")
    cl = control.interconnect([plant, Kc], inplist=["zdd"], outlist=["x_r"])
    t = np.arange(int(round(T / h))) * h
    zdd = np.sin(2 * np.pi * 10 * t)
    return control.input_output_response(cl, t, zdd, solve_ivp_method="LSODA")


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", default="benchmarks/results/sim.md")
    ap.add_argument("--batch", type=int, default=1024)
    ap.add_argument("--controller", help="controller JSON (as for workbench.simulate); default: builtin stand-in")
    a = ap.parse_args(argv)
    d = load("designs/zhang2005.toml")
    if a.controller:
        from workbench.sim.hinf_ctrl import residualize_fast
        from workbench.cli.simulate import load_controller
        K = residualize_fast(load_controller(a.controller), 1e5)   # the -1e8 mode, as for python-control
        kname = f"{a.controller} ({K.nstates} states after residualizing modes > 1e5 rad/s)"
    else:
        K = builtin_controller(d)
        kname = "the builtin stand-in (5 states)"
    rows = []
    sc30 = Scenario.from_design(d, "fig14", duration_s=30.0, metric_window_s=None)
    simulate(d, sc30.with_(duration_s=1.0), controller=K)                  # warm-up (imports, casadi build)
    r, c, w = timed(lambda: simulate(d, sc30, controller=K, backend="casadi"))
    rows.append(("hybrid 30 s, casadi generated step (VM)", 1, 30.0, c, w, r.status))
    r, c, w = timed(lambda: simulate(d, sc30.with_(duration_s=3.0), controller=K, backend="numpy"))
    rows.append(("hybrid 3 s, numpy step (reference path)", 1, 3.0, c, w, r.status))
    B = a.batch
    scb = [sc30.with_(duration_s=2.0, noise_seed=i) for i in range(B)]
    rb, c, w = timed(lambda: run_batch(d, scb, K, record=False))
    rows.append((f"hybrid 2 s x {B} scenarios, numpy vectorized", B, 2.0 * B, c, w,
                 f"{sum(s == 'ok' for s in rb['status'])}/{B} ok"))
    Tpc = 1.0
    _, c_pc, w_pc = timed(lambda: pc_loop(d, K, Tpc, 5e-4))
    rows.append(("python-control input_output_response (LSODA), plant+sat+K only, 1 s", 1, Tpc, c_pc, w_pc, "-"))
    r, c, w = timed(lambda: simulate(d, sc30.with_(duration_s=Tpc), controller=K, mode="hinf", backend="casadi"))
    rows.append(("workbench.sim same plant+sat+K (mode hinf, full loop evaluated), 1 s", 1, Tpc, c, w, r.status))
    load1 = os.getloadavg()[0]
    lines = ["## Simulator speed (`workbench.sim`)", "",
             "Command: `OMP_NUM_THREADS=1 /work/venv/bin/python benchmarks/bench_sim.py`", "",
             f"Integration step h = 5e-4 s (2 kHz = the implementation rate); controller: {kname}. Machine load average during the run: {load1:.1f} on {os.cpu_count()} cores "
             "(shared), so CPU seconds are the one-core measure.", "",
             "| run | scenarios | simulated s | CPU s | wall s | x real time (CPU) | status |",
             "| --- | ---: | ---: | ---: | ---: | ---: | --- |"]
    for name, n, sim, c, w, st in rows:
        lines.append(f"| {name} | {n} | {sim:g} | {c:.3f} | {w:.3f} | {sim / c:.1f} | {st} |")
    ours = rows[-1][2] / rows[-1][3]
    pcx = rows[-2][2] / rows[-2][3]
    full = rows[0][2] / rows[0][3]
    lines += ["", f"Ratio: on the same 1 s plant+sat+K loop workbench.sim runs {ours:.1f}x real time vs "
              f"python-control {pcx:.2f}x ({ours / pcx:.1f}x; our 1 s figure includes ~0.04 s of fixed set-up); "
              f"per simulated second the 30 s full hybrid run ({full:.0f}x) is {full / pcx:.1f}x python-control's "
              "plant+K-only rate, while also running the LSE, RST, supervisor and both latent loops.", ""]
    text = "\n".join(lines)
    print(text)
    os.makedirs(os.path.dirname(a.out), exist_ok=True)
    tmp = a.out + ".tmp"
    with open(tmp, "w") as f:
        f.write(text)
    os.replace(tmp, a.out)


if __name__ == "__main__":
    main()
