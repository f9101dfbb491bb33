"""Plotting helpers: each takes ``ax=`` and returns the artists (no plt.show)."""

from __future__ import annotations

import numpy as np

# matplotlib is imported by the plotting functions only: the simulator itself
# (and the tuning workers that import it) never draws.

__all__ = ["plot_fig8", "plot_run", "envelope"]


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


def plot_run(res, axes=None, design=None, max_points=None):
    """Time histories of one run on 5 axes: accelerations, control, C_L1 input,
    supervisor, estimates. ``max_points`` limits each curve to about that many samples
    (:func:`envelope`); None draws every sample."""
    import matplotlib.pyplot as plt

    if axes is None:
        _, axes = plt.subplots(5, 1, sharex=True, figsize=(9, 12))
    t = envelope(res.t, res.t, max_points)[0]
    s = {k: envelope(res.t, v, max_points)[1] for k, v in res.series.items() if np.shape(v) == np.shape(res.t)}
    h = []
    a = axes[0]
    h += a.plot(t, s["zdd"], lw=0.5, label="base z''")
    h += a.plot(t, s["xdd"], lw=0.5, label="isolated x''")
    a.set_ylabel("m/s^2"); a.legend(loc="upper right")
    a = axes[1]
    h += a.plot(t, s["u"], lw=0.6, label="u (plant)")
    h += a.plot(t, s["u_A"], lw=0.5, ls="--", label="u_A active")
    h += a.plot(t, s["u_L"], lw=0.5, ls=":", label="u_L latent")
    a.set_ylabel("V"); a.legend(loc="upper right")
    a = axes[2]
    h += a.plot(t, s["r_in"], lw=0.5, label="C_L1 input")
    h += a.plot(t, s["x_ref"], lw=0.5, label="x_ref")
    h += a.plot(t, s["x_r"], lw=0.5, label="x_r")
    a.set_ylabel("m"); a.legend(loc="upper right")
    a = axes[3]
    h += a.semilogy(t, np.maximum(np.abs(s["e_max"]), 1e-9), label="e_max (Eq. 19)")
    # decade labels as plain text (1e-06): the default 10^k labels go through mathtext's parser
    from matplotlib import ticker   # heavy, and only needed when plotting
    # decade ticks only (the ~50 minor ticks of a log axis are half the cost of drawing the figure)
    a.yaxis.set_major_formatter(ticker.LogFormatter(labelOnlyBase=True))
    a.yaxis.set_minor_locator(ticker.NullLocator())
    if design is not None:
        for v, n in ((design.supervisor.e1, "e1"), (design.supervisor.e2, "e2")):
            h.append(a.axhline(v, ls="--", lw=0.8, color="k"))
    a2 = a.twinx()
    h += a2.plot(t, s["sigma"], color="C3", lw=0.8, label="sigma (1 = MRAC)")
    a2.set_ylim(-0.1, 1.1)
    a.set_ylabel("m"); a.legend(loc="upper left"); a2.legend(loc="upper right")
    a = axes[4]
    if design is not None:
        th = np.array(design.plant.theta)
    else:
        th = np.ones(3)
    for k, n in enumerate(("a1_hat", "a2_hat", "b_hat")):
        h += a.plot(t, s[n] / th[k], label=f"{n} / nominal")
    a.set_ylabel("ratio"); a.set_xlabel("t (s)"); a.legend(loc="upper right")
    return h
