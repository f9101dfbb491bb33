"""A strip-chart PNG of a run's time histories, drawn straight onto matplotlib's Agg renderer.

``simulate`` writes a PNG of every run. Through matplotlib's figure and axes objects a 5-panel
chart costs ~0.33 s to draw and encode (tick, legend and text artists built and laid out one by
one), more than the whole 30 s jump run on the compiled simulator. This module draws the same
panels (:func:`workbench.sim.plots.run_panels`) with the renderer's own primitives (paths, text,
clip rectangles): frames, ticks at :class:`matplotlib.ticker.MaxNLocator` / decade positions,
the curves, dashed threshold lines, shaded MRAC intervals and a legend per panel, in ~0.1 s.
For interactive work (zoom, ``ax=``) use :func:`workbench.sim.plots.plot_run`.
"""

from __future__ import annotations

import io

import numpy as np

__all__ = ["stripchart_png", "log_ticks"]

# matplotlib's default colour cycle (tab10), so both renderings of a run look alike
COLORS = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b")
SHADE = (0.0, 0.0, 0.0, 0.08)          # MRAC-active intervals
# margins in pixels at 110 dpi (scaled with dpi): left holds the tick labels and the y label
_MARGIN = {"left": 88, "right": 18, "top": 34, "bottom": 44, "gap": 16}


def log_ticks(lo, hi):
    """Tick positions (log10 values) for a log axis showing [10**lo, 10**hi]: the decades, at
    most six of them; where fewer than two decades are in view, the 1-2-5 steps as well."""
    yt = np.arange(np.ceil(lo), np.floor(hi) + 1)
    if yt.size > 6:
        return yt[::int(np.ceil(yt.size / 6))]
    if yt.size < 2:
        dec = np.arange(np.floor(lo), np.ceil(hi) + 1)
        c = np.log10(np.outer(10.0 ** dec, (1.0, 2.0, 5.0)).ravel())
        yt = c[(c >= lo) & (c <= hi)]
    return yt


def stripchart_png(t, panels, *, spans=(), title="", xlabel="t (s)", figsize=(9.0, 12.0), dpi=100,
                   compress_level=1) -> bytes:
    """The panels stacked over a shared time axis, as PNG bytes.

    Parameters
    ----------
    t : (n,) array
        Sample times of every curve.
    panels : sequence of :class:`workbench.sim.plots.Panel`
        Top to bottom.
    spans : sequence of (t0, t1)
        Intervals shaded in every panel (the supervisor's MRAC intervals).
    title, xlabel : str
    figsize, dpi : the image is ``figsize × dpi`` pixels, as a matplotlib figure would be.
    compress_level : int
        zlib level of the PNG (1: a 15 % larger file than 6, a third of the encoding time).

    Returns
    -------
    bytes
    """
    from matplotlib.backends.backend_agg import RendererAgg
    from matplotlib.font_manager import FontProperties
    from matplotlib.path import Path
    from matplotlib.ticker import MaxNLocator
    from matplotlib.transforms import Affine2D, Bbox, IdentityTransform
    from PIL import Image

    W, H = int(round(figsize[0] * dpi)), int(round(figsize[1] * dpi))
    k = dpi / 110.0
    m = {n: v * k for n, v in _MARGIN.items()}
    R = RendererAgg(W, H, dpi)
    ident = IdentityTransform()
    font = FontProperties(size=8.5)
    big = FontProperties(size=10)

    def rect(x0, y0, x1, y1):
        return Path([[x0, y0], [x1, y0], [x1, y1], [x0, y1], [x0, y0]], closed=True)

    metrics = {}

    def extent(s, prop=font):
        """(width, height, descent) of ``s``, measured once per string and font."""
        key = (s, id(prop))
        if key not in metrics:
            metrics[key] = R.get_text_width_height_descent(s, prop, ismath=False)
        return metrics[key]

    def text(s, x, y, prop=font, ha="left", va="center", angle=0, color="black"):
        """``s`` anchored at (x, y) in bottom-up pixels (``ha``/``va`` as in matplotlib)."""
        w, h, d = extent(s, prop)
        gc = R.new_gc()
        gc.set_foreground(color)
        if angle == 0:
            x -= {"left": 0.0, "center": w / 2, "right": w}[ha]
            base = y - {"bottom": -d, "center": (h - d) / 2 - d / 2, "top": h - d}[va]
            R.draw_text(gc, x, H - base, s, prop, 0)
        else:                                           # 90°: reads upwards, centred on (x, y)
            R.draw_text(gc, x + (h - d) / 2, H - (y - w / 2), s, prop, 90)
        gc.restore()

    gc = R.new_gc()
    gc.set_linewidth(0)
    R.draw_path(gc, rect(0, 0, W, H), ident, rgbFace=(1, 1, 1, 1))
    gc.restore()
    t = np.asarray(t, float)
    t0, t1 = (float(t[0]), float(t[-1])) if t.size else (0.0, 1.0)
    t1 = t1 if t1 > t0 else t0 + 1.0
    x0, x1 = m["left"], W - m["right"]
    n = max(len(panels), 1)
    ph = (H - m["top"] - m["bottom"] - m["gap"] * (n - 1)) / n
    xt = [v for v in MaxNLocator(8).tick_values(t0, t1) if t0 - 1e-9 <= v <= t1 + 1e-9]
    if title:
        text(title, W / 2, H - m["top"] / 2, prop=big, ha="center")
    for i, p in enumerate(panels):
        y1 = H - m["top"] - i * (ph + m["gap"])
        y0 = y1 - ph
        ys = [np.log10(c.y) if p.log else np.asarray(c.y, float) for c in p.curves]
        hl = [(np.log10(v) if p.log else v, lab) for v, lab in p.hlines]
        finite = [y[np.isfinite(y)] for y in ys] + [np.array([v for v, _ in hl])]
        allv = np.concatenate(finite) if finite else np.zeros(0)
        lo, hi = (float(allv.min()), float(allv.max())) if allv.size else (0.0, 1.0)
        if hi - lo <= 1e-12 * max(abs(hi), 1.0):
            lo, hi = lo - 0.5 * max(abs(lo), 1.0), hi + 0.5 * max(abs(hi), 1.0)
        pad = 0.05 * (hi - lo)
        lo, hi = lo - pad, hi + pad
        sx, sy = (x1 - x0) / (t1 - t0), ph / (hi - lo)
        data = Affine2D().translate(-t0, -lo).scale(sx, sy).translate(x0, y0)
        clip = Bbox.from_extents(x0, y0, x1, y1)
        gc = R.new_gc()
        gc.set_clip_rectangle(clip)
        gc.set_linewidth(0)
        for a, b in spans:                                      # MRAC intervals, behind the curves
            R.draw_path(gc, rect(x0 + (a - t0) * sx, y0, x0 + (b - t0) * sx, y1), ident, rgbFace=SHADE)
        gc.set_linewidth(0.6 * k)
        gc.set_foreground((0.85, 0.85, 0.85))
        if p.log:
            yt = log_ticks(lo, hi)
        else:
            yt = np.array([v for v in MaxNLocator(5).tick_values(lo, hi) if lo <= v <= hi])
        for v in yt:                                            # grid
            py = y0 + (v - lo) * sy
            R.draw_path(gc, Path([[x0, py], [x1, py]]), ident)
        for v in xt:
            px = x0 + (v - t0) * sx
            R.draw_path(gc, Path([[px, y0], [px, y1]]), ident)
        gc.set_linewidth(0.8 * k)
        for v, _ in hl:                                         # thresholds, dashed
            gc.set_foreground("black")
            gc.set_dashes(0, [4 * k, 3 * k])
            py = y0 + (v - lo) * sy
            R.draw_path(gc, Path([[x0, py], [x1, py]]), ident)
        gc.set_dashes(0, None)
        for j, (c, y) in enumerate(zip(p.curves, ys)):
            gc.set_foreground(COLORS[j % len(COLORS)])
            gc.set_linewidth(c.lw * k)
            gc.set_dashes(*((0, [3 * k, 2 * k]) if c.dashed else (0, None)))
            R.draw_path(gc, Path(np.column_stack([t, y])), data)
        gc.restore()
        gc = R.new_gc()                                         # frame and ticks
        gc.set_linewidth(0.8 * k)
        gc.set_foreground("black")
        R.draw_path(gc, rect(x0, y0, x1, y1), ident)
        for v in yt:
            py = y0 + (v - lo) * sy
            R.draw_path(gc, Path([[x0 - 4 * k, py], [x0, py]]), ident)
            text(f"{10.0 ** v:.0e}".replace("e-0", "e-").replace("e+0", "e") if p.log else f"{v:.4g}",
                 x0 - 6 * k, py, ha="right")
        for v in xt:                        # time labels under the last panel only (shared axis)
            px = x0 + (v - t0) * sx
            R.draw_path(gc, Path([[px, y0 - 4 * k], [px, y0]]), ident)
            if i == n - 1:
                text(f"{v:g}", px, y0 - 6 * k, ha="center", va="top")
        gc.restore()
        text(p.ylabel, 14 * k, (y0 + y1) / 2, angle=90)
        # legend: a line sample and the label, right-aligned in a row at the panel's top
        items = [(COLORS[j % len(COLORS)], c.label, c.dashed) for j, c in enumerate(p.curves)]
        items += [("black", lab, True) for _, lab in hl if lab]
        if spans and i == 0:
            items.append(((0.75, 0.75, 0.75), "MRAC active (shaded)", False))
        xr = x1 - 8 * k
        yl = y1 - 10 * k
        width = sum(extent(lab)[0] + 32 * k for _, lab, _ in items)
        gb = R.new_gc()                         # a translucent box, so the labels read over the data
        gb.set_linewidth(0)
        R.draw_path(gb, rect(xr - width - 4 * k, yl - 8 * k, x1 - 2 * k, y1 - 2 * k), ident, rgbFace=(1, 1, 1, 0.8))
        gb.restore()
        for color, lab, dashed in reversed(items):
            w = extent(lab)[0]
            text(lab, xr, yl, ha="right", color="black")
            xr -= w + 4 * k
            gl = R.new_gc()
            gl.set_foreground(color)
            gl.set_linewidth(1.5 * k)
            if dashed:
                gl.set_dashes(0, [3 * k, 2 * k])
            R.draw_path(gl, Path([[xr - 16 * k, yl], [xr, yl]]), ident)
            gl.restore()
            xr -= 16 * k + 12 * k
    text(xlabel, (x0 + x1) / 2, 8 * k, ha="center", va="bottom")
    buf = io.BytesIO()
    img = Image.frombuffer("RGBA", (W, H), R.buffer_rgba(), "raw", "RGBA", 0, 1)
    # 256 colours are plenty for six curve colours and their antialiasing; the palette image
    # encodes in half the time of RGB and is ~40 % of its size
    img.convert("RGB").quantize(256, method=Image.Quantize.FASTOCTREE).save(buf, format="png",
                                                                           compress_level=compress_level)
    return buf.getvalue()
