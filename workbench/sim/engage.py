"""The engagement test of ``[supervisor] engage_check``: is the RST solved at the estimate
predicted to isolate better than the running H-infinity controller, on every plant of the
estimate's confidence segment, for the disturbance the accelerometer has measured?

Both loops are linear, so their isolation on a plant ``theta`` is a transfer function from the
base acceleration ``z''`` to the payload acceleration ``x'' = z'' + s^2 x_r``:

* RST (Sec. 4, Fig. 6) on the plant ``theta`` with the controller ``(R, S, T)`` solved at
  ``theta_hat``: ``x_r / z'' = G_ref B_p T g_den / (A_big R + B_big S)``
  (:func:`~workbench.sim.mrac.closed_loop_polys`, the LVDT filter G_f's denominator ``g_den``);
* H-infinity ``u = K_1 y_1 + K_2 y_2`` (``y_1 = x_r``, ``y_2 = z''``):
  ``x_r / z'' = G_p K_2 / (1 - G_p K_1)``, with K evaluated at ``e^{j w h_K}``.

With the measured spectrum ``S(w)`` of ``z''`` (a Hann-windowed FFT of the last
:data:`SPECTRUM_S` seconds of accelerometer samples), the predicted mean-square ratio of a loop is
``rho^2 = sum |1 - w^2 X(jw)|^2 S(w) / sum S(w)`` over the FFT bins in :data:`BAND_HZ`.

The confidence segment: the estimator is least certain along ``theta -> c theta`` (the scale of
the plant; :mod:`workbench.sim.mrac`), so the plants ``c theta_hat`` for ``c`` in
``[1 - spread, 1 + spread]`` (``[supervisor] engage_spread``) are checked, plus c = 1. The
test passes where, on every one of those plants, the RST's closed loop is stable (all poles
in ``Re s < -margin``, the robust check's rule) and ``rho_RST(c) < engage_margin rho_Hinf(c)``:
the comparison is between two predictions on the same plant, so an estimate's bias along the
segment enters both.

``[supervisor] engage_stroke``: the RST's predicted stroke. Under the RST ``x_r = X_RST z''``, so its
predicted mean square is ``var(z'') sum |X_RST(jw)|^2 S(w)`` (``var`` of the same record); the test
fails where that exceeds ``(engage_stroke x_max)^2`` on any plant of the segment (``x_max`` the
stroke limit). A failed stroke test is reported like an RST unstable on the segment (worst ratio
inf, :data:`UNSTABLE_M2`), so both the gate and the guard refuse the engagement: a reference model
with more gain below 1 Hz tracks a low-frequency base motion with a larger x_r than H-infinity does.

``[supervisor] abort_predicted``: the same H-infinity prediction, on the plant the RST in use was
solved at (c = 1), is refreshed for every row, under MRAC too (:meth:`EngagePredictor.hinf_ms`):
under MRAC it is the only knowledge of what H-infinity would do now, after the plant or the
disturbance changed since the engagement (:func:`~workbench.sim.supervisor.guard_step`).

Two evaluations of the same test: :meth:`EngagePredictor.passes`, :meth:`EngagePredictor.hinf_ms`
and :meth:`EngagePredictor.weights` are the per-row definitions (every kept bin, the product
polynomials); :meth:`EngagePredictor.refresh`, the engine's, evaluates all due rows at once: their
spectra in one FFT (:meth:`EngagePredictor.spectra`), the segment's stability in one
:func:`~workbench.sim.mrac.rst_robust` (kept per estimate and RST), both loops' responses on the
bins that carry each spectrum only, with the plant's polynomials per factor
(:meth:`EngagePredictor._responses`). The decisions are the same and the values equal to rounding
(``tests/sim/test_engage.py``: 1e-9 relative).
"""

from __future__ import annotations

import numpy as np

from workbench.sim.mrac import rst_robust
from workbench.sim.rst import big_polynomials, rst_structure

__all__ = ["SPECTRUM_S", "MIN_RECORD_S", "EVERY_S", "BAND_HZ", "N_SEGMENT", "UNSTABLE_M2", "EngagePredictor"]

SPECTRUM_S = 4.0            # s of accelerometer record in the spectrum (0.25 Hz bins: a 1 Hz line resolved)
MIN_RECORD_S = 1.0          # no prediction from less record than this (no engagement on it)
EVERY_S = 0.1               # the engine refreshes a row's test at most this often (and at least, while it is a candidate)
UNSTABLE_M2 = 1.0e6         # the predicted mean-square ratio reported for an RST unstable on the segment
BAND_HZ = (0.2, 200.0)      # bins counted (the accelerometer's useful band; above, x'' ~ z'' for both loops)
N_SEGMENT = 5               # plants c theta_hat on the confidence segment (c = 1 always among them)
SPECTRUM_BLOCK = 8         # records windowed and transformed together (8 x 4 s at 2 kHz: 512 kB, cache-sized)
CACHE_ROWS = 64             # segments kept (EngagePredictor._segment: one per estimate and RST seen, per row)


def _trim(a):
    """``a`` without leading zeros (``[0.]`` when all are zero): numpy's poly1d of an array."""
    a = np.atleast_1d(np.asarray(a, float))
    nz = np.flatnonzero(a)
    return a[nz[0]:] if nz.size else np.zeros(1)


def _pmul(a, b):
    """``np.polymul(a, b)`` of two coefficient arrays, without the poly1d objects."""
    return np.convolve(_trim(a), _trim(b))


def _horner(coef, x):
    """``p(x)`` of each row: ``coef`` (P, L) coefficients (highest first), ``x`` (P,) points."""
    y = np.zeros_like(x) + coef[:, 0]
    for j in range(1, coef.shape[1]):
        y = y * x + coef[:, j]
    return y


def _padd(a, b):
    """``np.polyadd(a, b)`` of two coefficient arrays: the shorter padded with leading zeros."""
    a, b = np.atleast_1d(np.asarray(a, float)), np.atleast_1d(np.asarray(b, float))
    if a.size < b.size:
        a = np.concatenate([np.zeros(b.size - a.size), a])
    elif b.size < a.size:
        b = np.concatenate([np.zeros(a.size - b.size), b])
    return a + b


class EngagePredictor:
    """The engagement test of one design, controller and step (constants per run).

    Parameters
    ----------
    design : Design (hybrid). K : the discrete H-infinity controller (``A, B, C, D, dt``; the
    simulator's :func:`~workbench.sim.hinf_ctrl.prepare_controller` form). h : simulation step (s).
    ref_tf : the skyhook reference as simulated (a TFSpec, :func:`~workbench.sim.reference.reference_tf`).
    spread, margin : ``engage_spread`` and ``engage_margin``.
    stroke : m, ``engage_stroke`` times the stroke limit (0: no stroke test).
    """

    def __init__(self, design, K, h, ref_tf, spread, margin, stroke=0.0):
        self.design, self.h, self.spread, self.margin = design, h, float(spread), float(margin)
        self.stroke = float(stroke)         # m, the largest predicted RMS of x_r under the RST (0: no test)
        self.n = max(8, int(round(SPECTRUM_S / h)))
        self.n_min = max(8, int(round(MIN_RECORD_S / h)))
        f = np.fft.rfftfreq(self.n, h)
        self.keep = (f >= BAND_HZ[0]) & (f <= BAND_HZ[1])
        kept = np.flatnonzero(self.keep)
        self.band = slice(int(kept[0]), int(kept[-1]) + 1)      # the kept bins are one run of bins
        w = 2 * np.pi * f[self.keep]
        self.s = 1j * w
        self.window = np.hanning(self.n)
        # the reference, G_f's denominator and K on the grid (fixed for the run)
        self.Gref = float(ref_tf.gain) * np.prod([self.s - complex(q) for q in ref_tf.zeros], axis=0) / np.prod(
            [self.s - complex(p) for p in ref_tf.poles], axis=0)
        st = rst_structure(design)
        self.st = st
        self.Gf = np.polyval(st.gnum, self.s) / np.polyval(st.gden, self.s)
        A, B, C, D = (np.asarray(M, float) for M in (K.A, K.B, K.C, K.D))
        # a discrete K at its own rate (z = e^{s dt}), a continuous one at s
        zs = np.exp(self.s * K.dt) if K.dt else self.s
        if A.shape[0]:
            Kz = np.stack([C @ np.linalg.solve(zi * np.eye(A.shape[0]) - A, B) + D for zi in zs])
        else:
            Kz = np.broadcast_to(D, (zs.size,) + D.shape)
        self.K1 = Kz[:, 0, 0]
        self.K2 = Kz[:, 0, 1] if Kz.shape[2] > 1 else np.zeros(zs.size)
        self.cs = np.unique(np.concatenate([np.linspace(1 - self.spread, 1 + self.spread, N_SEGMENT), [1.0]]))
        self._cache = {}
        # the batched evaluation's constants on the kept bins (refresh): s^2, s^n (A_p is monic),
        # G_f's polynomials; the index of c = 1 (H-infinity's prediction on the estimate itself)
        self.s2, self.sn = self.s ** 2, self.s ** st.n
        self.gden_s, self.gnum_s = np.polyval(st.gden, self.s), np.polyval(st.gnum, self.s)
        self.c_one = int(np.flatnonzero(self.cs == 1.0)[0])
        self._stable = {}               # the segment's stability per (estimate, R, S) seen (refresh)
        self._short = {}                # Hann windows of records shorter than SPECTRUM_S, by length
        self._buf = None                # the windowed records' buffer (spectra)
        self.deferred = {}              # row -> (k0, index) of a refresh deferred (refresh)
        self._kept = {}                 # k0 -> (estimates, R, S, T) of the rows deferred there

    def trace_identity(self):
        """The loop fingerprint's view of the predictor (:mod:`workbench.sim.fingerprint`): the
        traced step never reads it (the engine evaluates it and passes pay, m2 and qh as per-chunk
        parameters), so its constants stand for it, not its arrays and caches."""
        return ("EngagePredictor", self.h, self.spread, self.margin, self.stroke)

    def weights(self, y2):
        """The measured spectrum ``S(w)`` on the kept bins from the last samples ``y2`` (or None
        while fewer than :data:`SPECTRUM_S` seconds have been measured)."""
        y2 = np.asarray(y2, float)
        if y2.size < self.n_min or not np.all(np.isfinite(y2[-self.n:])):
            return None
        seg = y2[-self.n:]
        # a shorter record than SPECTRUM_S: its own Hann window, zero-padded onto the same bins
        win = self.window if seg.size == self.n else np.hanning(seg.size)
        P = np.abs(np.fft.rfft((seg - seg.mean()) * win, n=self.n)) ** 2
        P = P[self.keep]
        tot = P.sum()
        return P / tot if tot > 0 else None

    def level(self, y2):
        """The variance of the record :meth:`weights` reads (its last :data:`SPECTRUM_S` seconds;
        ``0`` while it is shorter than :data:`MIN_RECORD_S`)."""
        y2 = np.asarray(y2, float)
        if y2.size < self.n_min:
            return 0.0
        seg = y2[-self.n:]
        return float(np.mean((seg - seg.mean()) ** 2))

    def ratios(self, theta_plant, R, S, T, on=slice(None)):
        """The responses ``x''/z''`` of the RST loop and of the H-infinity loop on the plant
        ``theta_plant`` over the kept bins (or those of ``on``; complex arrays; stability is checked
        by the caller). The polynomials are :func:`~workbench.sim.mrac.closed_loop_polys`'s, formed
        here once per plant with the same operations (numpy's polymul is a convolution of the
        leading-zero-trimmed coefficients; its poly1d bookkeeping cost more than the rest of the
        test), so the values are the same bit for bit."""
        s = self.s[on]
        st = self.st
        th = np.asarray(theta_plant, float).ravel()
        A, Bg = (np.array([float(c) for c in p]) for p in big_polynomials([float(v) for v in th[:st.n_theta]], st))
        Bp = th[st.n - st.n_int:]
        num = _pmul(_pmul(Bp, T), st.gden)
        den = _padd(_pmul(A, R), _pmul(Bg, np.asarray(S)))
        Xm = self.Gref[on] * np.polyval(num, s) / np.polyval(den, s)
        # G_p = G_big / G_f (G_f's numerator a constant): closed_loop_polys(theta, [1], [0], [1])
        Gp = np.polyval(_pmul(_pmul(Bp, [1.0]), st.gden), s) / np.polyval(
            _padd(_pmul(A, [1.0]), _pmul(Bg, np.asarray([0.0]))), s)
        Xh = Gp * self.K2[on] / (1.0 - Gp * self.K1[on])
        return 1.0 + s ** 2 * Xm, 1.0 + s ** 2 * Xh

    def _plant(self, theta):
        """G_p = G_big / G_f as (numerator, denominator) coefficients (G_f's numerator is a constant
        for the designs the simulator takes: its denominator multiplies A_p):
        :func:`~workbench.sim.mrac.closed_loop_polys` at ``R = T = 1, S = 0``, formed with the
        same operations as :meth:`ratios` (no poly1d objects: the same values bit for bit)."""
        st = self.st
        th = np.asarray(theta, float).ravel()
        A, Bg = (np.array([float(c) for c in p]) for p in big_polynomials([float(v) for v in th[:st.n_theta]], st))
        Bp = th[st.n - st.n_int:st.i_b0 + 1]
        num = _pmul(_pmul(Bp, [1.0]), st.gden)
        den = _padd(_pmul(A, [1.0]), _pmul(Bg, np.asarray([0.0])))
        return num, den

    def hinf_ms(self, theta_hat, y2, spectra=None):
        """H-infinity's predicted mean-square ratio ``sum |1 - w^2 X_H(jw)|^2 S(w) / sum S(w)`` on
        each plant ``theta_hat`` (B, n_theta) for the spectrum of each record of ``y2`` (a list);
        :data:`UNSTABLE_M2` where there is no spectrum yet. ``spectra``: each row's :meth:`weights`
        of its record, when the caller has them already (then ``y2`` is not read)."""
        th = np.atleast_2d(np.asarray(theta_hat, float))
        out = np.full(th.shape[0], UNSTABLE_M2)
        for b in range(th.shape[0]):
            Wt = self.weights(y2[b]) if spectra is None else spectra[b]
            if Wt is None or not np.all(np.isfinite(th[b])):
                continue
            on = Wt > 1e-6 * Wt.max()
            Bp, Ap = self._plant(th[b])
            s = self.s[on]
            Gp = np.polyval(Bp, s) / np.polyval(Ap, s)
            Xh = Gp * self.K2[on] / (1.0 - Gp * self.K1[on])
            out[b] = float(np.sum(np.abs(1.0 + s ** 2 * Xh) ** 2 * Wt[on]))
        return out

    def passes(self, theta_hat, R, S, T, y2, spectra=None):
        """The test for each row: ``theta_hat`` (B, n_theta), the RST rows ``R, S, T`` solved at it,
        ``y2`` a list of each row's accelerometer record so far. Returns ``(ok, worst, m2)``: ok (B,)
        bool, worst (B,) the largest ``rho_RST / rho_Hinf`` over the segment (inf where unstable or
        no spectrum yet), m2 (B,) the largest predicted ``rho_RST^2`` (:data:`UNSTABLE_M2` there).
        ``spectra``: each row's :meth:`weights` of its record, when the caller has them already
        (then ``y2`` is not read)."""
        th = np.atleast_2d(np.asarray(theta_hat, float))
        nb = th.shape[0]
        worst, m2 = np.full(nb, np.inf), np.full(nb, UNSTABLE_M2)
        for b in range(nb):
            Wt = self.weights(y2[b]) if spectra is None else spectra[b]
            if Wt is None or not np.all(np.isfinite(R[b])):
                continue
            stable, resp = self._segment(th[b], R[b], S[b], T[b])
            if not stable:
                continue
            q, qm, qx = 0.0, 0.0, 0.0
            on = Wt > 1e-6 * Wt.max()           # the bins that carry the spectrum (a sine: a few)
            for m_all, h_all, x_all in resp:
                rm = float(np.sum(m_all[on] * Wt[on]))
                rh = float(np.sum(h_all[on] * Wt[on]))
                q, qm = max(q, float(np.sqrt(rm / rh))), max(qm, rm)
                qx = max(qx, float(np.sum(x_all[on] * Wt[on])))
            if self.stroke > 0 and self.level(y2[b]) * qx > self.stroke ** 2:
                continue                        # engage_stroke: refused like an unstable RST
            worst[b], m2[b] = q, qm
        return worst < self.margin, worst, m2

    def _segment(self, th, R, S, T):
        """``(stable, [(|x''/z''|^2 of the RST loop, of H-inf's) on every kept bin, per c])`` for
        one estimate and its RST: the robust check's rule on the box [c_lo, c_hi] x theta_hat, and
        the responses on the segment's plants. They depend on the estimate and its RST only, not
        on the spectrum, so they are kept for the estimate last seen (the RST is re-solved only
        when the estimate moves: a converged row re-tests on the same segment every
        :data:`EVERY_S`); the values are those computed without the cache, bit for bit."""
        key = (th.tobytes(), np.asarray(R, float).tobytes(), np.asarray(S, float).tobytes(),
               np.asarray(T, float).tobytes())
        hit = self._cache.get(key)
        if hit is not None:
            return hit
        seg = [tuple(sorted((self.cs[0] * v, self.cs[-1] * v))) for v in th]
        stable = bool(rst_robust(np.atleast_2d(R), np.atleast_2d(S), th[None, :], self.design, seg,
                                 n_grid=N_SEGMENT)[0])
        resp = []
        if stable:
            for c in self.cs:
                m, hh = self.ratios(c * th, R, S, T)
                # |X_RST|^2 = |x_r / z''|^2 from 1 + s^2 X (engage_stroke)
                resp.append((np.abs(m) ** 2, np.abs(hh) ** 2, np.abs(m - 1.0) ** 2 / np.abs(self.s) ** 4))
        if len(self._cache) >= CACHE_ROWS:
            self._cache.clear()
        self._cache[key] = (stable, resp)
        return stable, resp

    # -- the batched evaluation (the engine's refresh) -----------------------------------------
    def spectra(self, y2, rows, k0):
        """:meth:`weights` of the records ``y2[b][:k0]`` of ``rows`` in batched FFTs (the rows'
        records end at the same step ``k0``, so they have one length). Returns ``(W, valid)``:
        W (k, n_kept) each row's spectrum (zero where :meth:`weights` gives None), valid (k,) bool
        where it does not."""
        k, nk = rows.size, int(np.count_nonzero(self.keep))
        L = min(int(k0), self.n)
        if k == 0 or k0 < self.n_min:
            self._level = np.zeros(k)
            return np.zeros((k, nk)), np.zeros(k, bool)
        win = self.window if L == self.n else self._short.get(L)
        if win is None:
            win = self._short[L] = np.hanning(L)
        whole = isinstance(y2, np.ndarray) and y2.ndim == 2 and np.array_equal(rows, np.arange(y2.shape[0]))
        # the records SPECTRUM_BLOCK rows at a time, each block's mean, window and FFT while its rows
        # are in the cache (the same operations on each row as on the whole stack, bit for bit:
        # each row's mean, window and transform are its own); (Y - mean) * win in a buffer kept
        # between refreshes: a fresh temporary each time costs more in page faults than the FFT
        if self._buf is None:
            self._buf = np.empty((SPECTRUM_BLOCK, self.n))
        P = np.empty((k, self.band.stop - self.band.start))
        fin = np.empty(k, bool)
        self._level = np.empty(k)          # level()'s variance of each record (engage_stroke)
        for i0 in range(0, k, SPECTRUM_BLOCK):
            i1 = min(i0 + SPECTRUM_BLOCK, k)
            if whole:
                Y = y2[i0:i1, k0 - L:k0]
            elif isinstance(y2, np.ndarray) and y2.ndim == 2:
                Y = y2[rows[i0:i1], k0 - L:k0]
            else:
                Y = np.stack([np.asarray(y2[b], float)[k0 - L:k0] for b in rows[i0:i1]])
            mean = Y.mean(axis=1, keepdims=True)
            # a record with a non-finite sample has a non-finite mean; a finite mean means all finite
            # samples (the one exception, a sum overflowing, is rechecked sample by sample)
            f = np.isfinite(mean[:, 0])
            if not f.all():
                f[~f] = [bool(np.all(np.isfinite(Y[i]))) for i in np.flatnonzero(~f)]
                Y = np.where(f[:, None], Y, 0.0)
                mean = np.where(f[:, None], mean, 0.0)
            fin[i0:i1] = f
            Z = self._buf[:i1 - i0, :L]
            np.subtract(Y, mean, out=Z)
            self._level[i0:i1] = np.mean(Z ** 2, axis=1)
            np.multiply(Z, win, out=Z)
            P[i0:i1] = np.abs(np.fft.rfft(Z, n=self.n, axis=1)[:, self.band]) ** 2
        tot = P.sum(axis=1)
        valid = fin & (tot > 0)
        W = P / np.where(valid, tot, 1.0)[:, None]
        W[~valid] = 0.0
        return W, valid

    def _stable_rows(self, th, R, S):
        """:meth:`_segment`'s stability verdict for each row (``th``, ``R``, ``S`` (k, .)): the robust
        check's rule on each row's box ``[c_lo, c_hi] x theta_hat`` in one batched
        :func:`~workbench.sim.mrac.rst_robust` (each row's eigenvalues its own: the verdicts are
        the per-row ones), kept per (estimate, R, S) seen (an RST is re-solved only when its
        estimate moves)."""
        keys = [th[b].tobytes() + R[b].tobytes() + S[b].tobytes() for b in range(th.shape[0])]
        out = np.array([self._stable.get(q, False) for q in keys], bool)
        new = np.array([q not in self._stable for q in keys], bool)
        if new.any():
            t = th[new]
            lo, hi = self.cs[0] * t, self.cs[-1] * t
            box = np.stack([np.minimum(lo, hi), np.maximum(lo, hi)], axis=2)      # (k, n_theta, 2)
            got = rst_robust(R[new], S[new], t, self.design, box, n_grid=N_SEGMENT)
            out[new] = got
            if len(self._stable) > 16 * CACHE_ROWS ** 2:
                self._stable.clear()
            for q, v in zip((q for q, n in zip(keys, new) if n), got):
                self._stable[q] = bool(v)
        return out

    def _responses(self, th, W, use, rst=None, test=None):
        """The spectrum-weighted mean squares of both loops on every plant ``c theta`` of the
        segment, for the rows ``use`` (k,) bool of ``th`` (k, n_theta) with spectra ``W`` (k, n_kept):
        ``rh`` (n_c, k) H-infinity's ``sum |1 + s^2 X_H|^2 S``, and with ``rst = (R, S, T)`` and
        ``test`` (k,) bool, ``rm`` (n_c, k) the RST loop's (zero where not computed).

        Notes
        -----
        Evaluated on the bins that carry each row's spectrum only (:meth:`passes`' ``on``), all rows'
        bins in one flat array. The plant is affine in ``c``: ``A_p(c theta) = s^n + c P_a(s)``,
        ``B_p(c theta) = c P_b(s)`` (:func:`~workbench.sim.rst.big_polynomials`), so the
        polynomials are evaluated once per row (Horner) and combined per ``c``:
        ``X_RST = G_ref B_p T den_f / (A_p den_f R + B_p num_f S)``, ``G_p = B_p / A_p``,
        ``X_H = G_p K_2 / (1 - G_p K_1)``: :meth:`ratios`' transfer functions, in another
        order of the same products (equal to rounding).
        """
        st, k = self.st, th.shape[0]
        nc = self.cs.size
        rh, rm = np.zeros((nc, k)), np.zeros((nc, k))
        self._rx = np.zeros((nc, k))        # the RST's sum |X_RST|^2 S (engage_stroke)
        if not use.any():
            return rh, rm
        mx = W.max(axis=1, keepdims=True)
        ri, bi = np.nonzero((W > 1e-6 * mx) & use[:, None])
        w = W[ri, bi]
        s, s2, sn = self.s[bi], self.s2[bi], self.sn[bi]
        na = st.n - st.n_int
        t = th[ri]
        Pa = _horner(t[:, :na], s) * s ** st.n_int if na else np.zeros_like(s)
        Pb = _horner(t[:, na:st.i_b0 + 1], s)
        K1, K2 = self.K1[bi], self.K2[bi]
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            for j, c in enumerate(self.cs):
                Ap, Bp = sn + c * Pa, c * Pb
                Gp = Bp / Ap
                H = 1.0 + s2 * (Gp * K2 / (1.0 - Gp * K1))
                rh[j] = np.bincount(ri, weights=(H.real ** 2 + H.imag ** 2) * w, minlength=k)
            if rst is None or test is None or not test.any():
                return rh, rm
            sel = test[ri]
            rj, bj, wj = ri[sel], bi[sel], w[sel]
            sj, s2j, snj, Paj, Pbj = s[sel], s2[sel], sn[sel], Pa[sel], Pb[sel]
            Rv, Sv, Tv = (_horner(np.asarray(a, float)[rj], sj) for a in rst)
            gd, gn, Gr = self.gden_s[bj], self.gnum_s[bj], self.Gref[bj]
            for j, c in enumerate(self.cs):
                Ap, Bp = snj + c * Paj, c * Pbj
                X = Gr * (Bp * Tv * gd) / (Ap * gd * Rv + Bp * gn * Sv)
                M = 1.0 + s2j * X
                rm[j] = np.bincount(rj, weights=(M.real ** 2 + M.imag ** 2) * wj, minlength=k)
                self._rx[j] = np.bincount(rj, weights=(X.real ** 2 + X.imag ** 2) * wj, minlength=k)
        return rh, rm

    def due(self, k0, sigma, last, every_row):
        """The rows :meth:`refresh` evaluates at boundary ``k0``: ``(rows, every)``, the rows under
        H-infinity (``sigma < 0.5``) whose last test (``last``, steps) is :data:`EVERY_S` old, and with
        ``every_row`` (``abort_predicted``) every row whose last refresh is that old (else ``rows``)."""
        old = k0 - last >= EVERY_S / self.h
        rows = np.flatnonzero(old & (sigma < 0.5))
        return rows, (np.flatnonzero(old) if every_row else rows)

    def _values(self, k0, every, tested, th, Re, Se, Te, y2):
        """The refresh's numbers for the rows ``every`` (their estimates ``th`` and RST ``Re, Se, Te``,
        (k, .)) at boundary ``k0``: ``(wr, mm, q)``, the test's worst ratio and predicted mean square
        where ``tested`` (k,) bool (inf and :data:`UNSTABLE_M2` elsewhere) and H-infinity's predicted
        ratio on every row. Each row's numbers are its own (its FFT, stability check and sums), so any
        subset of rows gets the same values bit for bit."""
        # each due row's spectrum once, all in one FFT: the test and H-infinity's prediction read it
        W, valid = self.spectra(y2, every, k0)
        # passes(): the rows under H-infinity with a spectrum and a finite RST, stable on the segment
        test = tested & valid & np.all(np.isfinite(Re), axis=1)
        if test.any():
            test[test] = self._stable_rows(th[test], Re[test], Se[test])
        use = valid & np.all(np.isfinite(th), axis=1)
        rh, rm = self._responses(th, W, use | test, (Re, Se, Te), test)
        with np.errstate(divide="ignore", invalid="ignore"):
            q = np.fmax.reduce(np.vstack([np.zeros((1, th.shape[0])), np.sqrt(rm / rh)]), axis=0)
        qm = np.fmax.reduce(np.vstack([np.zeros((1, th.shape[0])), rm]), axis=0)
        if self.stroke > 0:             # engage_stroke: refused like an RST unstable on the segment
            qx = np.fmax.reduce(np.vstack([np.zeros((1, th.shape[0])), self._rx]), axis=0)
            test = test & ~(self._level * qx > self.stroke ** 2)
        return np.where(test, q, np.inf), np.where(test, qm, UNSTABLE_M2), np.where(use, rh[self.c_one], UNSTABLE_M2)

    def refresh(self, k0, sigma, solved, y2, last, pay, m2, qh=None, worst=None, defer=None):
        """The engine's refresh at the chunk boundary ``k0`` (steps), ``solved = (theta_rst, rst)``
        the rows' estimates and their ``rst = (R, S, T)`` solved at them (one argument: an RST
        is read only with the estimate it was solved at): the rows under H-infinity
        (``sigma`` (B,) < 0.5: only an engagement from H-infinity is tested) whose last test
        (``last`` (B,) steps, updated in place) is :data:`EVERY_S` old are tested again on the
        accelerometer record ``y2[b][:k0]``. With ``qh`` (B,) (``abort_predicted``) every row
        that is due, under MRAC too, gets H-infinity's predicted ratio :meth:`hinf_ms` at
        ``theta_rst``. ``worst`` (B,), when given, is updated in place with the tested rows'
        largest ratio (``pay = worst < margin``: the relaxed tuning model's smooth test in the
        margin). ``defer`` (B,) bool: due rows under H-infinity whose numbers no step can read
        before their next refresh (:mod:`workbench.sim.deferral`): their refresh is recorded
        (``last``) and its inputs kept, their numbers left as they are until
        :meth:`evaluate_deferred` computes them (the same numbers). Returns ``(pay, m2,
        changed)``, or ``(pay, m2, qh, changed)`` with ``qh`` (new arrays)."""
        theta_rst, (R, S, T) = solved
        rows, every = self.due(k0, sigma, last, qh is not None)
        changed = False
        if defer is not None and every.size:
            lazy = defer[every] & (sigma[every] < 0.5)
            # the inputs of the refreshes these rows skip (their numbers are a function of them alone),
            # kept once per refresh: row -> (k0, its index in the kept arrays)
            skip = every[lazy]
            if skip.size:
                self._kept[int(k0)] = tuple(np.array(a[skip], float) for a in (theta_rst, R, S, T))
                for j, b in enumerate(skip.tolist()):
                    self.deferred[b] = (int(k0), j)
            for b in every[~lazy].tolist():
                self.deferred.pop(b, None)
            live = {k for k, _ in self.deferred.values()}
            for k in [k for k in self._kept if k not in live]:
                del self._kept[k]
            last[every[lazy]] = k0
            every = every[~lazy]
            rows = rows[~defer[rows]]
        if not every.size:
            return (pay, m2, changed) if qh is None else (pay, m2, qh, changed)
        th = np.ascontiguousarray(theta_rst[every], dtype=float)
        Re, Se, Te = (np.ascontiguousarray(a[every], dtype=float) for a in (R, S, T))
        tested = np.isin(every, rows)
        wr, mm, q = self._values(k0, every, tested, th, Re, Se, Te, y2)
        if rows.size:
            wr, mm = wr[tested], mm[tested]
            ok = wr < self.margin
            if worst is not None:
                worst[rows] = wr
            pay, m2 = pay.copy(), m2.copy()
            changed = bool(np.any(pay[rows] != ok) or np.any(m2[rows] != mm))
            pay[rows], m2[rows] = ok.astype(float), mm
        if qh is None:
            last[rows] = k0
            return pay, m2, changed
        qh = qh.copy()
        changed = changed or bool(np.any(qh[every] != q))
        qh[every] = q
        last[every] = k0
        return pay, m2, qh, changed

    def evaluate_deferred(self, rows, y2, pay, m2, qh=None, worst=None):
        """The numbers of the deferred refreshes of ``rows`` (:meth:`refresh`'s ``defer``), computed
        now from the inputs kept then (the boundary, the estimate and RST of the row at that
        boundary; the record ``y2[b][:k0]`` does not change): the same numbers bit for bit as that
        refresh would have given. Returns new ``(pay, m2, qh)`` (``qh`` None without it)."""
        pay, m2 = pay.copy(), m2.copy()
        qh = None if qh is None else qh.copy()
        groups = {}
        for b in np.asarray(rows).tolist():
            k0, j = self.deferred.pop(b)
            groups.setdefault(k0, []).append((b, j))
        for k0, bj in groups.items():
            idx = np.array([b for b, _ in bj])
            at = np.array([j for _, j in bj])
            th, Re, Se, Te = (np.ascontiguousarray(a[at], dtype=float) for a in self._kept[k0])
            wr, mm, q = self._values(k0, idx, np.ones(idx.size, bool), th, Re, Se, Te, y2)
            if worst is not None:
                worst[idx] = wr
            pay[idx], m2[idx] = (wr < self.margin).astype(float), mm
            if qh is not None:
                qh[idx] = q
        return pay, m2, qh
