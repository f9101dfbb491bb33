r"""Loop margins (classical and disk) and a μ-based robustness report.

Loop convention: negative feedback around ``L = K G`` broken at the plant
input; for a MIMO loop a *loop-at-a-time* margin breaks one input channel
``j`` with the other loops closed:

.. math:: L_j = L_{jj} - L_{j r} (I + L_{r r})^{-1} L_{r j}.

Disk margin (skew σ = 0, "balanced"): the largest α such that the loop stays
stable for every complex gain in the disk with real-axis intercepts
``[(1 − α/2)/(1 + α/2), (1 + α/2)/(1 − α/2)]``,

.. math:: α = 1 / \max_ω |S(jω) − ½|, \quad S = (1 + L)^{-1},

(for simultaneous MIMO perturbations ``α = 1/\max_ω μ(S − I/2)`` with a
diagonal complex structure).  Disk gain margin
``20 log10((1 + α/2)/(1 − α/2))`` dB, disk phase margin ``2 atan(α/2)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import control
import numpy as np
from scipy.optimize import brentq, minimize_scalar

from workbench.analysis.blocks import Block, BlockStructure, as_block_structure
from workbench.analysis.mu import MuResult, mu_bounds
from workbench.analysis.mu_interval import IntervalCertificate, certify_intervals
from workbench.errors import OK, OK_STATUSES, UNSTABLE, SystemShapeError
from workbench.lti.freq import default_grid, frequency_response, has_integrator
from workbench.lti.norms import is_stable
from workbench.lti.realize import structural_minimal

__all__ = ["LoopMargins", "loop_margins", "classical_margins", "break_loop", "disk_margin", "DiskMargin",
           "RobustReport", "robust_report"]


@dataclass(frozen=True)
class DiskMargin:
    """Symmetric (σ = 0) disk margin.

    Attributes
    ----------
    alpha : float
        Disk size α (``inf`` if ``S ≡ ½``, 0 if the loop is unstable).
    gain_margin_db : float
        ``20 log10((1 + α/2)/(1 − α/2))`` (``inf`` for α ≥ 2).
    phase_margin_deg : float
        ``2 atan(α/2)`` in degrees.
    frequency : float
        Where ``|S − ½|`` (or μ) peaks, rad/s.
    method : str
        ``"siso"`` (|S − ½| peak, refined), ``"mu"`` (simultaneous MIMO) or
        ``"unstable"`` (the closed loop is unstable: α = 0).
    """

    alpha: float
    gain_margin_db: float
    phase_margin_deg: float
    frequency: float
    method: str

    @property
    def status(self) -> str:
        """``UNSTABLE`` for an unstable closed loop, else ``OK``."""
        return UNSTABLE if self.method == "unstable" else OK

    @property
    def ok(self) -> bool:
        """The margin is of a stable closed loop."""
        return self.status in OK_STATUSES


@dataclass(frozen=True)
class LoopMargins:
    """Classical and disk margins of one loop.

    Attributes
    ----------
    gain_margin_db : float
        Classical gain margin in dB (``inf`` when the phase never crosses −180°).
    phase_crossover : float
        Frequency of the gain margin (rad/s, ``nan`` if none).
    phase_margin_deg : float
        Classical phase margin in degrees (``inf`` when |L| never crosses 1).
    gain_crossover : float
        Frequency of the phase margin (rad/s, ``nan`` if none).
    disk : DiskMargin
    closed_loop_stable : bool
        Stability of ``(1 + L)^{-1}`` (margins are meaningful only when True).
    channel : int or None
        Broken input channel of a MIMO loop (None for SISO).
    crosscheck : dict
        ``control.disk_margins`` on the same grid (``alpha``, ``gm_db``,
        ``pm_deg``), as independent evidence.
    """

    gain_margin_db: float
    phase_crossover: float
    phase_margin_deg: float
    gain_crossover: float
    disk: DiskMargin
    closed_loop_stable: bool
    channel: int | None
    crosscheck: dict

    @property
    def status(self) -> str:
        """``UNSTABLE`` when the closed loop is unstable (the margins mean nothing), else ``OK``."""
        return OK if self.closed_loop_stable and self.disk.ok else UNSTABLE

    @property
    def ok(self) -> bool:
        """The loop is closed-loop stable, so its margins are meaningful."""
        return self.status in OK_STATUSES


def break_loop(L, channel: int):
    """Loop-at-a-time transfer ``L_j`` (SISO) of a square MIMO loop with the others closed."""
    L = control.ss(L)
    if L.ninputs != L.noutputs:
        raise SystemShapeError(f"the loop L = K G must be square, got {L.noutputs}x{L.ninputs}")
    n = L.ninputs
    if not (0 <= channel < n):
        raise SystemShapeError(f"channel must be in 0..{n - 1}, got {channel}")
    if n == 1:
        return L
    r = [i for i in range(n) if i != channel]
    Ljj = L[channel, channel]
    Ljr = L[[channel], r]
    Lrj = L[r, [channel]]
    Lrr = L[r, r]
    I = control.ss([], [], [], np.eye(n - 1))
    out = Ljj - Ljr * control.feedback(I, Lrr) * Lrj
    try:
        out = control.minreal(out, verbose=False)
    except Exception:  # pragma: no cover - minreal is an optional nicety
        pass
    return out


def _disk_from_alpha(alpha, w, method):
    a = float(alpha)
    gm = np.inf if a >= 2 * (1 - 1e-9) else 20 * np.log10((1 + a / 2) / (1 - a / 2))
    pm = np.degrees(2 * np.arctan(a / 2)) if np.isfinite(a) else 180.0
    return DiskMargin(alpha=a, gain_margin_db=float(gm), phase_margin_deg=float(pm), frequency=float(w),
                      method=method)


#: Decades the margins' default grid reaches beyond the loop's and the closed loop's poles
#: (above the fastest; below the slowest the tail of :func:`default_grid` adds its decades).
GRID_DECADES = 2
#: Log points of the margins' default grid.
GRID_POINTS = 2000


def _grid(L, omega, S=None):
    """``omega``, or the margins' grid: ω = 0, then dense (2000 log points) from well below the
    slowest to two decades beyond the fastest pole of the loop ``L`` *and* of the closed loop
    ``S`` (a slow closed-loop pole, e.g. of a loop with ``L(0)`` near −1, is where ``S`` peaks;
    the loop's own poles would not show it), so every crossing is bracketed before it is
    refined. Poles within 1e-9 of the origin are integrators and do not stretch it; ω = 0 is
    kept for them too (``S`` is finite there; ``L`` itself is then evaluated at ω > 0 only)."""
    if omega is not None:
        return np.asarray(omega, float).ravel()
    sys = L if S is None else control.append(control.ss(L), control.ss(S))
    w = default_grid(sys, GRID_POINTS, decades=GRID_DECADES, zeros=False, include_resonances=False,
                     min_magnitude=1e-9, dc=False)
    return np.concatenate([[0.0], w])


def _sensitivity(L):
    """``S = (I + L)^{-1}`` of a square loop."""
    n = L.ninputs
    return control.feedback(control.ss([], [], [], np.eye(n)), L)


def _refine_peak(fun, w, k):
    """The largest ``fun(ω)`` near grid point ``k``: a bounded scalar search between its
    neighbours (in log ω, or in ω when the left neighbour is DC), the upper end pushed a decade
    out when the peak is the grid's last point. Returns ``(ω, value)``."""
    a = w[max(k - 1, 0)]
    b = w[k + 1] if k + 1 < len(w) else 10.0 * w[k]
    best_w, best = w[k], fun(w[k])
    if not b > a:
        return best_w, best
    if a > 0:
        r = minimize_scalar(lambda lw: -fun(np.exp(lw)), bounds=(np.log(a), np.log(b)), method="bounded",
                            options={"xatol": 1e-10})
        x = float(np.exp(r.x))
    else:
        r = minimize_scalar(lambda x: -fun(x), bounds=(0.0, b), method="bounded", options={"xatol": 1e-12 * b})
        x = float(r.x)
    if -r.fun > best:
        best_w, best = x, -r.fun
    return best_w, best


def disk_margin(L, omega=None) -> DiskMargin:
    r"""Symmetric disk margin of a loop (SISO: exact peak; MIMO: simultaneous, via μ).

    Parameters
    ----------
    L : control.StateSpace or TransferFunction
        Loop transfer (square).
    omega : array, optional
        Frequency grid (used as given). Default: ω = 0, a tail five decades below the
        slowest pole of ``L`` and of ``S = (I + L)^{-1}``, and 2000 log points up to two
        decades beyond the fastest (:func:`workbench.lti.freq.default_grid`). A loop with an
        integrator is no exception: ``S`` has no pole at the origin (``S(0)`` is finite, 0 in
        the integrating channel), so ω = 0 is evaluated on ``S`` as every other point.

    Returns
    -------
    DiskMargin

    Notes
    -----
    SISO: :math:`α = 1/\max_ω |S − ½|`; MIMO: :math:`α = 1/\max_ω μ_Δ(S − I/2)`
    with Δ = diag(δ_1, ..., δ_n), δ_i complex.

    *Over what set the result holds*: the maximum is taken over the grid, ω → ∞
    (``S(∞) = (I + D_L)^{-1}``) and refinements of the grid's peak: SISO, a bounded scalar
    search between the peak's neighbours (from DC when the peak is at ω = 0, a decade beyond
    the grid when it is at its upper end); MIMO, the adaptive grid of
    :func:`~workbench.analysis.mu.mu_bounds` around every local maximum. Since the μ value
    used is an upper bound, α is a guaranteed lower bound on the disk margin *restricted to
    those frequencies*; between grid points it is not certified (a peak narrower than the
    grid spacing that the refinement does not find could lower the true margin). With the
    default grid a DC minimum is always seen, and a minimum below the grid's lowest
    nonzero point is within the tail's relative resolution (see ``tail_decades`` of
    :func:`~workbench.lti.freq.default_grid`) of the DC value.
    """
    L = control.ss(L)
    if L.ninputs != L.noutputs:
        raise SystemShapeError(f"the loop must be square, got {L.noutputs}x{L.ninputs}")
    n = L.ninputs
    S = _sensitivity(L)
    if not is_stable(S):
        return _disk_from_alpha(0.0, np.nan, "unstable")
    w = np.unique(_grid(L, omega, S))
    S_inf = np.asarray(S.D, float) - 0.5 * np.eye(n)
    if n == 1:
        mag = np.abs(frequency_response(S, w)[:, 0, 0] - 0.5)
        k = int(np.argmax(mag))
        best_w, best = _refine_peak(lambda x: abs(frequency_response(S, [x])[0, 0, 0] - 0.5), w, k)
        if abs(S_inf[0, 0]) > best:
            best_w, best = np.inf, abs(S_inf[0, 0])
        return _disk_from_alpha(np.inf if best == 0 else 1.0 / best, best_w, "siso")
    Sh = S - control.ss([], [], [], 0.5 * np.eye(n))
    res = mu_bounds(Sh, [(1, 1)] * n, w, include_resonances=False)
    best, best_w = res.peak_upper, res.peak_omega
    at_inf = mu_bounds(S_inf, [(1, 1)] * n)
    if at_inf.peak_upper > best:
        best, best_w = at_inf.peak_upper, np.inf
    return _disk_from_alpha(np.inf if best == 0 else 1.0 / best, best_w, "mu")


def classical_margins(L, omega):
    r"""Smallest gain margin and phase margin of a SISO loop, from crossings
    of its frequency response located on ``omega`` and refined by Brent's
    method on the exact response.

    :func:`control.stability_margins` works on the polynomial form of a
    state-space model; for the paper's 23-state loop (poles from 1e-5 to
    3e4 rad/s) that conversion loses the crossings and it returns ``inf``
    for both margins. Here every crossing is bracketed on the grid:
    ``|L(jω)| = 1`` (phase margin ``180° + ∠L``) and ``Im L(jω) = 0`` with
    ``Re L < 0`` (gain margin ``1/|L|``).

    The real axis is also met at the two ends of the Nyquist curve: at ω = 0 (when ``L`` has
    no integrator and ``omega`` contains 0) and at ω → ∞ (``L(∞) = D``); where ``L(0)`` or
    ``D`` is negative it is a phase crossover too (gain margin ``1/|L(0)|`` at
    ``ω_pc = 0``, ``1/|D|`` at ``ω_pc = inf``). A loop with an integrator is evaluated at
    ``ω > 0`` only. The margins are those of the crossings bracketed on ``omega`` (a sign
    change between neighbours) plus the two ends.

    Returns
    -------
    (gm, pm_deg, w_pc, w_gc)
        ``gm`` as a ratio (``inf`` when the phase never crosses −180°),
        ``pm_deg`` in degrees (``inf`` when |L| never crosses 1).
    """
    w = np.asarray(omega, float)
    Lss = control.ss(L)
    if has_integrator(Lss, 1e-9):
        w = w[w > 0]
    Lw = frequency_response(Lss, w)[:, 0, 0]

    def Lof(x):
        return frequency_response(Lss, [x])[0, 0, 0]

    def roots(fun, vals):
        out = []
        for k in np.nonzero(np.sign(vals[:-1]) * np.sign(vals[1:]) < 0)[0]:
            lo = np.log(w[k]) if w[k] > 0 else np.log(w[k + 1]) - 40.0
            try:
                out.append(brentq(lambda lw: fun(np.exp(lw)), lo, np.log(w[k + 1]), xtol=1e-13))
            except ValueError:
                continue
        return [float(np.exp(r)) for r in out]

    gm, wpc = np.inf, np.nan
    ends = [(float(x), complex(v)) for x, v in zip(w[w == 0], Lw[w == 0])]
    ends.append((np.inf, complex(np.asarray(Lss.D, float)[0, 0])))
    for x, Lx in ends:
        if Lx.real < 0 and 1.0 / abs(Lx) < gm:
            gm, wpc = 1.0 / abs(Lx), x
    for x in roots(lambda x: Lof(x).imag, Lw.imag):
        Lx = Lof(x)
        if Lx.real < 0 and 1.0 / abs(Lx) < gm:
            gm, wpc = 1.0 / abs(Lx), x
    pm, wgc = np.inf, np.nan
    for x in roots(lambda x: abs(Lof(x)) - 1.0, np.abs(Lw) - 1.0):
        ph = float(np.degrees(np.angle(Lof(x))))
        m = (180.0 + ph) % 360.0
        m = m - 360.0 if m > 180.0 else m
        if abs(m) < abs(pm):
            pm, wgc = m, x
    return gm, pm, wpc, wgc


def loop_margins(L, *, channel: int | None = None, omega=None) -> LoopMargins:
    r"""Gain, phase and disk margins of ``L = K G`` at the plant input.

    Parameters
    ----------
    L : control.StateSpace or TransferFunction
        Loop transfer, negative feedback.  SISO, or square MIMO with ``channel``.
    channel : int, optional
        Input channel broken for a MIMO loop (loop-at-a-time, others closed).
    omega : array, optional
        Grid for the classical and disk margins and the cross-check (used as given).
        Default: ω = 0, a tail below the slowest pole of the loop and the closed loop,
        2000 log points to two decades beyond the fastest (see :func:`disk_margin`).

    Returns
    -------
    LoopMargins

    Notes
    -----
    The classical margins come from :func:`classical_margins` (gain margin
    ``1/|L(jω_pc)|`` at ``∠L = −180°``, phase margin ``180° + ∠L(jω_gc)``
    at ``|L| = 1``, crossings refined on the exact response); the disk margin from
    :func:`disk_margin`, cross-checked with :func:`control.disk_margins`.
    """
    L = control.ss(L)
    if L.ninputs != L.noutputs:
        raise SystemShapeError(f"the loop L = K G must be square, got {L.noutputs}x{L.ninputs}")
    if L.ninputs > 1:
        if channel is None:
            raise SystemShapeError("a MIMO loop needs channel= (the plant input to break); "
                                   "use disk_margin(L) for simultaneous perturbations")
        Lj = break_loop(L, channel)
    else:
        if channel not in (None, 0):
            raise SystemShapeError(f"a SISO loop has only channel 0, got {channel}")
        Lj, channel = L, None
    one = control.ss([], [], [], [[1.0]])
    Lj = control.ss(Lj)
    Sj = control.feedback(one, Lj)
    stable = bool(is_stable(Sj))
    w = _grid(Lj, omega, Sj if stable else None)
    gm, pm, wpc, wgc = classical_margins(Lj, w)
    gm_db = float(np.inf if (gm is None or not np.isfinite(gm)) else 20 * np.log10(gm))
    pm = float(np.inf if (pm is None or not np.isfinite(pm)) else pm)
    dm = disk_margin(Lj, w)
    try:
        # python-control evaluates L itself: not at the DC point of an integrating loop
        a, g, p = control.disk_margins(Lj, w[w > 0] if has_integrator(Lj, 1e-9) else w)
        cross = {"alpha": float(a), "gm_db": float(g), "pm_deg": float(p)}
    except Exception as exc:  # pragma: no cover - evidence only
        cross = {"error": repr(exc)}
    return LoopMargins(gain_margin_db=gm_db, phase_crossover=float(wpc) if np.isfinite(gm_db) else np.nan,
                       phase_margin_deg=pm, gain_crossover=float(wgc) if np.isfinite(pm) else np.nan,
                       disk=dm, closed_loop_stable=stable, channel=channel, crosscheck=cross)


@dataclass(frozen=True)
class RobustReport:
    r"""Nominal performance, robust stability and robust performance of a closed loop.

    Attributes
    ----------
    omega : ndarray
        Frequency grid (rad/s) of the three curves.
    nominal_performance : ndarray
        σ̄(N_perf(jω)), the performance channel alone.
    nominal_performance_peak, nominal_performance_omega : float
    robust_stability : MuResult
        μ of the uncertainty channel over the uncertainty blocks.
    robust_performance : MuResult
        μ of ``[unc; perf]`` over the uncertainty blocks plus the full performance block.
    stability_margin : float
        ``1/μ̄_RS`` peak on the grid: every structured Δ with σ̄(Δ) < this keeps the loop
        stable at the grid's frequencies (μ̄ is an upper bound there), not between them.
    stability_certificate, performance_certificate : IntervalCertificate or None
        μ_RS and μ_RP bounded on every frequency of [``omega_from``, ∞) (``omega_from`` is 0
        unless the channel has a pole at ω = 0), between grid points too, when ``ok``
        (:func:`workbench.analysis.mu_interval.certify_intervals`; None for a frequency
        response given as an array). ``stability_certificate.margin`` is the stability
        margin that holds there.
    stability_margin_upper : float
        ``1/μ_RS`` lower-bound peak: a destabilising Δ of this size exists (attained at
        one frequency; no set needed).
    stability_margin_omega : float
        Where μ_RS peaks.
    rp_peak : float
        Robust performance upper-bound peak on the grid (≤ 1: robust performance at the
        grid's frequencies; on every frequency only by ``performance_certificate``).

    :meth:`holds_over` says, for each number, the set it holds over in this report.
    """

    omega: np.ndarray
    nominal_performance: np.ndarray
    nominal_performance_peak: float
    nominal_performance_omega: float
    robust_stability: MuResult
    robust_performance: MuResult
    stability_margin: float
    stability_margin_upper: float
    stability_margin_omega: float
    rp_peak: float
    stability_certificate: IntervalCertificate | None = None
    performance_certificate: IntervalCertificate | None = None

    @property
    def status(self) -> str:
        """The first status of (robust stability, robust performance) that is not ``OK``."""
        for s in (self.robust_stability.status, self.robust_performance.status):
            if s != OK:
                return s
        return OK

    @property
    def ok(self) -> bool:
        """Both μ analyses are usable (:attr:`MuResult.ok`)."""
        return bool(self.robust_stability.ok and self.robust_performance.ok)

    def holds_over(self) -> dict:
        """Over what set each number of the report holds: ``{name: description}``.

        Grid numbers (``nominal_performance_peak``, ``stability_margin``, ``rp_peak``) hold at
        the grid's frequencies only; the certificates' numbers on a half-line of frequencies
        when the certificate is ``ok``, else they are not claimed; ``stability_margin_upper``
        is attained (a destabilising Δ of that size exists)."""
        def grid(res):
            w = np.asarray(res.omega, float)
            w = w[np.isfinite(w)]
            if w.size == 0:
                return "the response's points only (no frequencies given)"
            return (f"the {w.size} grid frequencies in [{w.min():.3g}, {w.max():.3g}] rad/s only "
                    "(not between them)")

        def cert(c):
            if c is None:
                return "not certified (no state-space system, or certify=False)"
            if not c.ok:
                return f"not certified ({c.status})"
            return f"every frequency of [{c.omega_from:.3g}, inf) rad/s"

        return {
            "nominal_performance_peak": grid(self.robust_performance),
            "stability_margin": grid(self.robust_stability),
            "stability_margin_upper": "attained: a destabilising structured perturbation of this size exists",
            "rp_peak": grid(self.robust_performance),
            "stability_certificate.margin": cert(self.stability_certificate),
            "performance_certificate.bound": cert(self.performance_certificate),
        }


def _certify_channel(channel, blocks, mu) -> IntervalCertificate:
    """:func:`certify_intervals` of one channel's structural minimal realization (which itself
    tries the Hessenberg coordinates where its first level is not proved)."""
    return certify_intervals(structural_minimal(channel), blocks, mu)


def robust_report(closed_loop, blocks, perf_rows, perf_cols, unc_rows, unc_cols, omega=None, *, certify=True,
                  **mu_options):
    r"""Nominal performance, robust stability (μ_RS), robust performance (μ_RP).

    Parameters
    ----------
    closed_loop : control.StateSpace or (n, rows, cols) frequency response
    blocks : BlockStructure or mussv list
        Either the uncertainty structure of the ``unc`` channel (the RP
        structure then adds one complex full ``len(perf_cols) × len(perf_rows)``
        performance block), or the full RP structure over ``[unc; perf]``
        (its leading blocks must then exactly cover the ``unc`` channel).
    perf_rows, perf_cols, unc_rows, unc_cols : sequence of int
        Index lists into the closed loop's outputs (rows) and inputs (cols).
        For the paper's loop (rows [z, e1, e2], cols [w, d1..d4]):
        ``unc_rows=[0], unc_cols=[0], perf_rows=[1, 2], perf_cols=[1, 2, 3, 4]``.
    omega : array, optional
        Frequencies (for an array input: labels of its frequencies).
    certify : bool
        For a system: also certify both μ upper bounds on the whole of [0, ∞)
        (:func:`workbench.analysis.mu_interval.certify_intervals`).
    **mu_options
        Passed to :func:`workbench.analysis.mu.mu_bounds`.

    Returns
    -------
    RobustReport

    Notes
    -----
    NP: :math:`\max_ω σ̄(N_{22})`; RS: :math:`\max_ω μ_{Δ_u}(N_{11})`, stability
    margin :math:`1/\max_ω μ_{Δ_u}(N_{11})`; RP: :math:`\max_ω μ_{diag(Δ_u, Δ_p)}(N)`.
    """
    idx = {}
    for name, v in (("perf_rows", perf_rows), ("perf_cols", perf_cols), ("unc_rows", unc_rows),
                    ("unc_cols", unc_cols)):
        arr = np.asarray(v, dtype=int).ravel()
        if arr.size == 0:
            raise SystemShapeError(f"{name} must list at least one index")
        idx[name] = arr
    if isinstance(closed_loop, (control.StateSpace, control.TransferFunction)):
        ss = control.ss(closed_loop)
        nout, nin = ss.noutputs, ss.ninputs
    else:
        arr = np.asarray(closed_loop, complex)
        if arr.ndim == 2:
            arr = arr[None]
        if arr.ndim != 3:
            raise SystemShapeError(f"closed_loop must be an LTI system or an (n, rows, cols) array, got {arr.shape}")
        ss = None
        nout, nin = arr.shape[1:]
    for name, lim in (("perf_rows", nout), ("unc_rows", nout), ("perf_cols", nin), ("unc_cols", nin)):
        a = idx[name]
        if a.min() < 0 or a.max() >= lim:
            raise SystemShapeError(f"{name}={a.tolist()} out of range for a closed loop with "
                                   f"{nout} outputs and {nin} inputs")
    rows = np.concatenate([idx["unc_rows"], idx["perf_rows"]])
    cols = np.concatenate([idx["unc_cols"], idx["perf_cols"]])
    if len(set(rows.tolist())) != rows.size or len(set(cols.tolist())) != cols.size:
        raise SystemShapeError("the uncertainty and performance channels overlap (repeated row/col index)")
    bs = as_block_structure(blocks)
    nu_r, nu_c = idx["unc_rows"].size, idx["unc_cols"].size
    npr, npc = idx["perf_rows"].size, idx["perf_cols"].size
    if bs.m_shape == (nu_r, nu_c):
        bs_rs = bs
        bs_rp = BlockStructure(bs.blocks + (Block("full", npc, npr),))
    elif bs.m_shape == (nu_r + npr, nu_c + npc):
        acc_r = acc_c = 0
        k = 0
        while k < len(bs.blocks) and (acc_r, acc_c) != (nu_r, nu_c):
            acc_r += bs.blocks[k].cols
            acc_c += bs.blocks[k].rows
            k += 1
        if (acc_r, acc_c) != (nu_r, nu_c) or k == len(bs.blocks):
            raise SystemShapeError(f"the leading blocks of {bs.mussv()} do not exactly cover the "
                                   f"{nu_r}x{nu_c} uncertainty channel")
        bs_rs = BlockStructure(bs.blocks[:k])
        bs_rp = bs
    else:
        raise SystemShapeError(
            f"blocks {bs.mussv()} need M of shape {bs.m_shape}; expected the uncertainty channel "
            f"{(nu_r, nu_c)} or the whole [unc; perf] channel {(nu_r + npr, nu_c + npc)}")
    if ss is not None:
        w = default_grid(ss) if omega is None else np.asarray(omega, float).ravel()
        F = frequency_response(ss, w)
    else:
        F = arr
        w = np.full(F.shape[0], np.nan) if omega is None else np.asarray(omega, float).ravel()
    rp = mu_bounds(F[:, rows][:, :, cols], bs_rp, w, **mu_options) if ss is None else \
        mu_bounds(ss[rows.tolist(), cols.tolist()], bs_rp, w, **mu_options)
    rs = mu_bounds(F[:, idx["unc_rows"]][:, :, idx["unc_cols"]], bs_rs, w, **mu_options) if ss is None else \
        mu_bounds(ss[idx["unc_rows"].tolist(), idx["unc_cols"].tolist()], bs_rs, w, **mu_options)
    wn = rp.omega
    Fn = F if ss is None else frequency_response(ss, wn)
    npv = np.linalg.norm(Fn[:, idx["perf_rows"]][:, :, idx["perf_cols"]], 2, axis=(1, 2))
    k = int(np.argmax(npv))
    cert_rs = cert_rp = None
    if ss is not None and certify:
        # each channel without the closed-loop states it neither excites nor sees (an exact
        # reduction): such a mode near the axis (a weight's slow pole on another channel) is a
        # Hamiltonian eigenvalue at every level, which no interval around it could ever prove
        cert_rp = _certify_channel(ss[rows.tolist(), cols.tolist()], bs_rp, rp)
        cert_rs = _certify_channel(ss[idx["unc_rows"].tolist(), idx["unc_cols"].tolist()], bs_rs, rs)
    return RobustReport(
        omega=wn, nominal_performance=npv, nominal_performance_peak=float(npv[k]),
        nominal_performance_omega=float(wn[k]), robust_stability=rs, robust_performance=rp,
        stability_margin=float(np.inf if rs.peak_upper == 0 else 1.0 / rs.peak_upper),
        stability_margin_upper=float(np.inf if rs.peak_lower == 0 else 1.0 / rs.peak_lower),
        stability_margin_omega=rs.peak_omega, rp_peak=rp.peak_upper, stability_certificate=cert_rs,
        performance_certificate=cert_rp)
