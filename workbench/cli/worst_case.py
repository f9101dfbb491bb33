"""``simulate DESIGN --worst-case-delta K_SCALE --out DIR``: μ in the time domain (issue 14 item 2).

The H-infinity loop (mode hinf, no saturation, LVDT noise as the only excitation)
runs with the truth plant ``G_p (1 + W_Delta Delta)``, Δ the μ lower bound's
destabilizing perturbation realized as a stable real-rational Δ(s) and scaled to
``K_SCALE x`` the robust-stability margin (:func:`workbench.validation.worst_case_run`).
``DIR/metrics.json`` says whether the loop stayed bounded, the growth rate
fitted from the response and the closed loop's rightmost pole from the LFT;
``DIR/worst_case_delta.png`` (unless ``--no-plots``) shows ``x_r`` and its envelope.

The controller simulated is the one ``simulate`` would run (``--controller``, the
cache, or a new synthesis); μ needs its continuous form: the ``"reduced"`` (else
``"full"``) entry of the same ``controller.json`` (a continuous controller file is
used as it is). With ``--worst-case-continuous`` the continuous controller itself is
simulated (at 1e-5 s), which is the check the growth rate is matched on; the
implemented discrete controller runs at its own sample time.

Exit status 0 when the verdict is the expected one (bounded for ``K_SCALE < 1``,
unbounded for ``K_SCALE > 1``), 4 otherwise, 2 for usage errors.
"""

from __future__ import annotations

import io
import json
from pathlib import Path

import numpy as np

from workbench.artefacts import atomic_write_bytes, statespace_from_dict
from workbench.cli.cache import controller_path
from workbench.cli.common import EXIT_DESIGN, EXIT_FAILURE, EXIT_OK, report_error
from workbench.validation import worst_case_run

__all__ = ["analysis_controller", "run"]


def analysis_controller(controller_arg, design, K):
    """The continuous controller μ is computed with: ``K`` itself when continuous, else the
    ``"reduced"`` / ``"full"`` entry of the controller file (``--controller`` file or folder,
    else the user's cache). Raises ``ValueError`` when there is none."""
    if K.dt in (0, None) or K.dt is False:
        return K
    path = Path(controller_arg) if controller_arg and controller_arg != "builtin" else controller_path(design)
    if path.is_dir():
        path = path / "controller.json"
    try:
        d = json.loads(path.read_text())
    except (OSError, ValueError):
        d = {}
    for key in ("reduced", "full"):
        if isinstance(d.get(key), dict) and not (d[key].get("dt") or 0):
            return statespace_from_dict(d[key])   # written by synthesize (statespace_to_dict)
    raise ValueError(f"--worst-case-delta: the mu analysis needs the continuous controller, and {path} holds "
                     "no 'reduced' or 'full' entry (give a synthesize output folder with --controller)")


def run(design, K, args, src) -> int:
    """Run the worst-case simulation for ``simulate``'s parsed ``args``; write ``metrics.json``."""
    out = Path(args.out)
    k = float(args.worst_case_delta)
    if not (np.isfinite(k) and k > 0):
        return report_error(f"--worst-case-delta must be a positive number, got {k}", code=EXIT_DESIGN)
    try:
        Ka = analysis_controller(args.controller, design, K)
        Ksim = Ka if args.worst_case_continuous else K
        r = worst_case_run(design, Ksim, k, K_analysis=Ka)
    except ValueError as exc:
        return report_error(f"{exc}", debug=args.debug, code=EXIT_DESIGN)
    metrics = {"scenario": "worst-case-delta", "controller_source": src, **r.to_dict(),
               "status": r.status, "truth_plant": r.result.metrics.get("truth_plant"),
               "expected": "bounded" if k < 1 else "unbounded", "verdict": "bounded" if r.bounded else "unbounded"}
    if not args.no_plots:
        import matplotlib   # only when a plot is drawn (an import of a second that --no-plots runs never pay)

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(8, 4))
        x = r.result.series["x_r"]
        ax.semilogy(r.result.t, np.abs(x) + 1e-30, lw=0.5, label="|x_r|")
        if r.predicted_pole.real > 0 and r.fit.get("fit_from_s") == r.fit.get("fit_from_s"):
            t0 = r.fit["fit_from_s"]
            tt = np.linspace(t0, r.fit["fit_to_s"], 50)
            i0 = int(np.searchsorted(r.result.t, t0))
            ax.semilogy(tt, np.nanmax(np.abs(x[i0:i0 + 200])) * np.exp(r.predicted_pole.real * (tt - t0)), "k--",
                        label=f"LFT pole: Re = {r.predicted_pole.real:.3g} /s")
        ax.set_ylim(bottom=1e-10)        # the excitation is 1e-7 m of LVDT noise: below is the start-up
        ax.set_xlabel("t [s]")
        ax.set_title(f"worst-case Delta at {k:g} x margin ({r.margin:.3g}): {metrics['verdict']}, "
                     f"fitted growth {r.growth_rate:.3g} /s")
        ax.legend(loc="upper left")
        buf = io.BytesIO()
        fig.savefig(buf, format="png", dpi=110)
        plt.close(fig)
        atomic_write_bytes(out / "worst_case_delta.png", buf.getvalue())
    atomic_write_bytes(out / "metrics.json", json.dumps(metrics, indent=2, default=float).encode())
    print(f"worst-case Delta at {k:g} x margin {r.margin:.4g} (omega0 {r.omega0:.4g} rad/s): {metrics['verdict']}; "
          f"fitted growth {r.growth_rate:.4g} /s, LFT rightmost pole {r.predicted_pole.real:.4g} "
          f"{r.predicted_pole.imag:+.4g}j")
    if metrics["verdict"] != metrics["expected"]:
        return report_error(f"worst-case Delta at {k:g} x margin: {metrics['verdict']}, expected "
                            f"{metrics['expected']}", code=EXIT_FAILURE)
    return EXIT_OK
