"""Plotting helpers: each takes ``ax=`` and returns the artists (no plt.show)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from workbench.sim.supervisor import POISON

# matplotlib is imported by the plotting functions only: the simulator itself
# (and the tuning workers that import it) never draws.

__all__ = ["plot_fig8", "plot_run", "run_panels", "Panel", "Curve", "envelope"]


def envelope(t, y, max_points):
    """``(t, y)`` reduced to at most about ``max_points`` samples that draw the same picture.

    Consecutive samples are grouped in buckets of equal size; each bucket gives its minimum and
    maximum (in the order they occur), placed at the bucket's first and last time, so peaks and
    bursts survive (a plain stride would drop them). A bucket spans less than a pixel at
    ``max_points`` of the order of a screen's width, so the placement is invisible. The times
    depend only on ``len(t)`` and ``max_points``: every curve of a run gets the same ``t``.
    Series with at most ``max_points`` samples are returned as they are.
    """
    t, y = np.asarray(t, float), np.asarray(y, float)
    n = len(t)
    if max_points is None or n <= max_points:
        return t, y
    per = int(np.ceil(2 * n / max_points))
    m = n // per
    tb, yb = t[:m * per].reshape(m, per), y[:m * per].reshape(m, per)
    with np.errstate(invalid="ignore"):
        i_lo = np.argmin(np.where(np.isnan(yb), np.inf, yb), axis=1)
        i_hi = np.argmax(np.where(np.isnan(yb), -np.inf, yb), axis=1)
    rows = np.arange(m)
    lo, hi = yb[rows, i_lo], yb[rows, i_hi]
    first = np.where(i_lo <= i_hi, lo, hi)
    second = np.where(i_lo <= i_hi, hi, lo)
    tt = np.column_stack([tb[:, 0], tb[:, -1]]).ravel()
    yy = np.column_stack([first, second]).ravel()
    return np.r_[tt, t[m * per:]], np.r_[yy, y[m * per:]]


def plot_fig8(freq, ratios: dict, ax=None):
    """Acceleration RMS ratio vs disturbance frequency (Fig. 8)."""
    import matplotlib.pyplot as plt

    ax = ax or plt.gca()
    style = {"mrac": "o-", "hinf": "s-", "theoretical_I": "--", "theoretical_II": ":"}
    label = {"mrac": "MRAC (converged)", "hinf": "H-infinity", "theoretical_I": "Theoretical I (Eq. 18)",
             "theoretical_II": "Theoretical II (Eq. 2)"}
    hs = [ax.plot(freq, v, style.get(k, "-"), label=label.get(k, k))[0] for k, v in ratios.items()]
    ax.set_xlabel("disturbance frequency (Hz)")
    ax.set_ylabel("acceleration RMS ratio")
    ax.grid(True, alpha=0.3)
    ax.legend()
    return hs


@dataclass(frozen=True)
class Curve:
    """One plotted series: its label, values (already reduced by :func:`envelope`), style."""

    label: str
    y: np.ndarray
    lw: float = 0.5
    dashed: bool = False


@dataclass(frozen=True)
class Panel:
    """One strip of a run's chart: y label, curves, log scale, labelled horizontal lines."""

    ylabel: str
    curves: tuple
    log: bool = False
    hlines: tuple = ()


def run_panels(res, design=None, max_points=None):
    """What a run's chart shows, for either renderer (:func:`plot_run`, the CLI's
    :func:`workbench.sim.stripchart.stripchart_png`).

    Returns
    -------
    (t, panels, spans)
        The common sample times, five :class:`Panel` (accelerations; control signals; the C_L1
        input with x_ref and x_r; e_max of Eq. 19 on a log scale with the thresholds e1, e2; the
        estimates over their nominal values), and the intervals ``(t0, t1)`` where the
        supervisor ran MRAC (σ = 1).
    """
    t = envelope(res.t, res.t, max_points)[0]
    s = {k: envelope(res.t, v, max_points)[1] for k, v in res.series.items() if np.shape(v) == np.shape(res.t)}
    th = np.array(design.plant.theta) if design is not None else np.ones(3)
    hl = ((design.supervisor.e1, "e1, e2"), (design.supervisor.e2, "")) if design is not None else ()
    panels = (
        Panel("m/s^2", (Curve("base z''", s["zdd"]), Curve("isolated x''", s["xdd"]))),
        Panel("V", (Curve("u (plant)", s["u"], lw=0.6), Curve("u_A active", s["u_A"], dashed=True),
                    Curve("u_L latent", s["u_L"], dashed=True))),
        Panel("m", (Curve("C_L1 input", s["r_in"]), Curve("x_ref", s["x_ref"]), Curve("x_r", s["x_r"]))),
        # POISON marks "no valid window" (before the first window ends, or one with a sensor fault):
        # a gap in the curve, not a value of 1 km that would squash the thresholds' scale
        Panel("m", (Curve("e_max (Eq. 19; gaps: no valid window)",
                          np.where(s["e_max"] >= POISON, np.nan, np.maximum(np.abs(s["e_max"]), 1e-9)), lw=0.8),),
              log=True, hlines=hl),
        Panel("ratio", tuple(Curve(f"{n} / nominal", s[n] / th[k], lw=0.8)
                             for k, n in enumerate(("a1_hat", "a2_hat", "b_hat")))),
    )
    # MRAC intervals from the full-rate σ (the envelope's min/max pairs would blur the edges)
    sig = np.asarray(res.series["sigma"]) > 0.5
    edges = np.flatnonzero(np.diff(np.r_[0, sig.astype(np.int8), 0]))
    tt = np.asarray(res.t, float)
    dt = float(tt[1] - tt[0]) if tt.size > 1 else 0.0
    spans = tuple((float(tt[a]), float(tt[b - 1]) + dt) for a, b in zip(edges[::2], edges[1::2]))
    return t, panels, spans


def plot_run(res, axes=None, design=None, max_points=None):
    """Time histories of one run on 5 matplotlib axes (:func:`run_panels`): accelerations,
    control, C_L1 input, supervisor (e_max and the thresholds; MRAC intervals shaded in every
    panel), estimates. ``max_points`` limits each curve to about that many samples
    (:func:`envelope`); None draws every sample. Returns the curves' line handles."""
    import matplotlib.pyplot as plt
    from matplotlib import ticker   # heavy, and only needed when plotting

    if axes is None:
        _, axes = plt.subplots(5, 1, sharex=True, figsize=(9, 12))
    t, panels, spans = run_panels(res, design, max_points)
    h = []
    for a, p in zip(axes, panels):
        for c in p.curves:
            h += a.plot(t, c.y, lw=c.lw, ls="--" if c.dashed else "-", label=c.label)
        for v, lab in p.hlines:
            h.append(a.axhline(v, ls="--", lw=0.8, color="k", label=lab or None))
        for t0, t1 in spans:
            a.axvspan(t0, t1, color="0.92", lw=0, zorder=0)
        if p.log:
            a.set_yscale("log")
            # decade labels as plain text (1e-06): the default 10^k labels go through mathtext's
            # parser; decade ticks only (the ~50 minor ticks of a log axis are half the drawing)
            a.yaxis.set_major_formatter(ticker.LogFormatter(labelOnlyBase=True))
            a.yaxis.set_minor_locator(ticker.NullLocator())
        a.set_ylabel(p.ylabel)
        a.legend(loc="upper right")
    axes[len(panels) - 1].set_xlabel("t (s)")
    return h
