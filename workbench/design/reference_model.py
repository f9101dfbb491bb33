"""The tunable reference model ``G_m`` of the MRAC (Eq. 9, Sec. 4).

Parameterization
----------------
The design's ``G_m`` fixes the STRUCTURE: its zeros (kept fixed; the paper's
``-1.6`` and ``-100``) and its pole factors, each either a complex pair
``s^2 + 2 zeta w s + w^2`` (the paper's two pairs, ``w = 610.3, 602.1``
rad/s, ``zeta = 0.819, 0.664``) or a real pole ``s + p`` (the paper's ``1``
and ``160``). The tuned parameters are ``log w, log zeta`` per pair and
``log p`` per real pole (in the design's order of factors). By construction

* every pole is in the open left half plane (``w, zeta, p > 0``);
* the relative degree is the design's (paper: 6 - 2 = 4 >= 4, Sec. 4:
  that of ``G_big = G_f G_p``);
* the DC gain is exactly 1: the gain is ``prod(poles) / prod(zeros)``,
  i.e. ``B_m(0) = A_m(0)``. (The paper's Eq. 9 has the rounded gain 1.350e11,
  DC gain 0.99977; the paper's candidate keeps Eq. 9 verbatim.)

Bandwidth
---------
As in the paper ("bandwidth 32 Hz (-45 deg)", the comment of Eq. 9 in
``designs/zhang2005.toml``), the bandwidth is the lowest frequency at which
the phase of ``G_m(j w)`` reaches -45 deg (paper: 31.5 Hz). The magnitude
is no good for this ``G_m``: its lag-lead and lead-lag pairs make ``|G_m|``
dip to 0.63 between 2 and 100 rad/s, so a -3 dB definition jumps. Tuning
keeps it at or below ``[mrac].noise_limit_hz`` (Sec. 4: the reference model
must not ask for tracking where the sensors are noise): the smooth
constraint is ``phase(G_m(j w_k)) <= -pi/4`` at ``w_k = 2 pi f_noise
{1, 1.5, 2, 3}`` (:meth:`ReferenceModelFamily.phase`; the phase is the sum
of its factors' angles, continuous in the parameters), and every proposal is
checked numerically (:meth:`ReferenceModelFamily.bandwidth_hz`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from workbench.errors import DesignError
from workbench.lti.realize import TFSpec

__all__ = ["ReferenceModelFamily", "PHASE_CHECK_FACTORS", "BANDWIDTH_PHASE", "check_reference_model",
           "check_guard_zeros"]

BANDWIDTH_PHASE = -math.pi / 4          # the paper's -45 deg bandwidth (Eq. 9)
PHASE_CHECK_FACTORS = (1.0, 1.5, 2.0, 3.0)


@dataclass(frozen=True)
class ReferenceModelFamily:
    """The ``G_m`` family of a design (module docstring).

    Attributes
    ----------
    zeros : tuple of complex
        Fixed zeros (Eq. 9).
    kinds : tuple of str
        ``"pair"`` or ``"real"`` per pole factor.
    paper : tuple of float
        The parameters of the design's own ``G_m``.
    """

    zeros: tuple
    kinds: tuple
    paper: tuple

    # -- construction ---------------------------------------------------
    @classmethod
    def from_tf(cls, G_m: TFSpec) -> "ReferenceModelFamily":
        """The family through the design's ``G_m`` (its zeros fixed, its poles
        the starting point)."""
        poles = [complex(p) for p in G_m.poles]
        kinds, params, used = [], [], [False] * len(poles)
        for i, p in enumerate(poles):
            if used[i]:
                continue
            used[i] = True
            if abs(p.imag) > 1e-9 * max(1.0, abs(p)):
                j = next(k for k in range(len(poles)) if not used[k] and abs(poles[k] - p.conjugate())
                         <= 1e-9 * max(1.0, abs(p)))
                used[j] = True
                w = abs(p)
                kinds.append("pair")
                params += [math.log(w), math.log(-p.real / w)]
            else:
                kinds.append("real")
                params.append(math.log(-p.real))
        return cls(tuple(complex(z) for z in G_m.zeros), tuple(kinds), tuple(params))

    @property
    def n(self) -> int:
        """Number of parameters."""
        return len(self.paper)

    @property
    def names(self) -> list:
        out, ip, ir = [], 0, 0
        for k in self.kinds:
            if k == "pair":
                ip += 1
                out += [f"log_omega_{ip}", f"log_zeta_{ip}"]
            else:
                ir += 1
                out.append(f"log_p_{ir}")
        return out

    def _factors(self, p):
        """Per pole factor: ('pair', w, zeta) or ('real', p), from log params
        (floats or casadi)."""
        exp = _exp_of(p)
        out, i = [], 0
        for k in self.kinds:
            if k == "pair":
                out.append(("pair", exp(p[i]), exp(p[i + 1])))
                i += 2
            else:
                out.append(("real", exp(p[i])))
                i += 1
        return out

    # -- polynomials (generic: floats or casadi scalars) -----------------
    def polys(self, p):
        """``(B_m, A_m)`` coefficient lists (highest power first) of the
        unity-DC-gain model at parameters ``p`` (floats or casadi)."""
        den = [1.0]
        for f in self._factors(p):
            den = _polymul(den, [1.0, 2.0 * f[2] * f[1], f[1] * f[1]] if f[0] == "pair" else [1.0, f[1]])
        zp = list(np.real(np.poly(np.array(self.zeros, dtype=complex)))) if self.zeros else [1.0]
        gain = den[-1] / zp[-1]                              # DC gain B_m(0)/A_m(0) = 1
        return [gain * c for c in zp], den

    def phase(self, p, w):
        """Continuous phase of ``G_m(j w)`` (rad) at ``w`` (rad/s): the sum of
        the factors' angles, each in ``(0, pi)``; floats or casadi."""
        ca = _casadi_or_none(p)
        atan2 = ca.atan2 if ca is not None else math.atan2
        ph = 0.0
        for z in self.zeros:                                 # left-half-plane zeros: + angle
            ph = ph + atan2(w - z.imag, -z.real)
        for f in self._factors(p):
            if f[0] == "pair":
                ph = ph - atan2(2.0 * f[2] * f[1] * w, f[1] * f[1] - w * w)
            else:
                ph = ph - atan2(w, f[1])
        return ph

    def bandwidth_constraints(self, p, noise_limit_hz):
        """``phase(w_k) - (-pi/4)`` at ``w_k = 2 pi noise_limit_hz * PHASE_CHECK_FACTORS``;
        all <= 0 keeps the -45 deg bandwidth at or below the noise limit."""
        w0 = 2 * math.pi * float(noise_limit_hz)
        return [self.phase(p, w0 * f) - BANDWIDTH_PHASE for f in PHASE_CHECK_FACTORS]

    # -- numeric ----------------------------------------------------------
    def poles(self, p) -> list:
        out = []
        for f in self._factors([float(v) for v in p]):
            if f[0] == "pair":
                out += list(np.roots([1.0, 2.0 * f[2] * f[1], f[1] * f[1]]))
            else:
                out.append(-f[1])
        return [complex(x) for x in out]

    def tf(self, p) -> TFSpec:
        """The unity-DC-gain ``G_m`` at parameters ``p`` as a TFSpec."""
        num, den = self.polys([float(v) for v in p])
        zp = np.real(np.poly(np.array(self.zeros, dtype=complex))) if self.zeros else np.array([1.0])
        return TFSpec(tuple(self.zeros), tuple(self.poles(p)), float(num[0] / zp[0]))

    def scale_mask(self) -> np.ndarray:
        """1 on the parameters that set G_m's speed: the natural frequencies of
        the pole pairs and the real poles faster than the fastest zero (the
        paper's 160; not the lag pole at 1 rad/s, which shapes G_m with the
        zero at 1.6 below 1 Hz), 0 elsewhere (dampings, slow poles)."""
        zmax = max((abs(z) for z in self.zeros), default=0.0)
        m, i = [], 0
        for k in self.kinds:
            if k == "pair":
                m += [1.0, 0.0]
                i += 2
            else:
                m.append(1.0 if math.exp(self.paper[i]) > zmax else 0.0)
                i += 1
        return np.array(m)

    def scaled(self, factor: float) -> tuple:
        """The design's G_m with its speed (:meth:`scale_mask`) times ``factor``:
        the parameters of ``G_m(s / factor)`` in the fast poles, the design's
        zeros, slow poles and dampings kept (bandwidth ~ factor x 31.6 Hz)."""
        return tuple(np.asarray(self.paper) + math.log(factor) * self.scale_mask())

    def bounds(self, factor: float, damping: tuple, omega_max: float):
        """Box of the parameters: each natural frequency / real pole within
        ``[1/factor, factor]`` times the design's (and <= ``omega_max``),
        each damping in ``damping``; returns ``(lb, ub)`` (log units)."""
        lb, ub, i = [], [], 0
        lf, lw = math.log(factor), math.log(omega_max)
        for k in self.kinds:
            lb.append(min(self.paper[i] - lf, lw))
            ub.append(min(self.paper[i] + lf, lw))
            if k == "pair":
                lb.append(math.log(damping[0]))
                ub.append(math.log(damping[1]))
                i += 2
            else:
                i += 1
        return lb, ub

    def bandwidth_hz(self, p) -> float:
        """Lowest frequency (Hz) at which the phase reaches -45 deg."""
        ph = lambda w: self.phase([float(v) for v in p], w) - BANDWIDTH_PHASE  # noqa: E731
        w = np.logspace(-1, 5, 1201)
        v = np.array([ph(x) for x in w])
        i = np.flatnonzero(v <= 0)
        if i.size == 0:
            return math.inf
        k = int(i[0])
        if k == 0:
            return float(w[0] / (2 * math.pi))
        lo, hi = w[k - 1], w[k]
        for _ in range(60):
            mid = math.sqrt(lo * hi)
            lo, hi = (mid, hi) if ph(mid) > 0 else (lo, mid)
        return float(hi / (2 * math.pi))

    def describe(self, p=None, tf: TFSpec | None = None, noise_limit_hz=None) -> dict:
        """JSON-safe description for reports: the TOML table (roots form),
        poles, zeros, gain, DC gain, relative degree, bandwidth (-45 deg),
        the named parameters (None: the design's own ``G_m``, ``tf``)."""
        pp = self.paper if p is None else [float(v) for v in p]
        if tf is None:
            tf = self.tf(pp)
        d = {"G_m": toml_table(tf), "poles": [[c.real, c.imag] for c in map(complex, tf.poles)],
             "zeros": [[c.real, c.imag] for c in map(complex, tf.zeros)], "gain": float(tf.gain),
             "dc_gain": float(np.real(tf.dc_gain())), "relative_degree": int(tf.relative_degree),
             "bandwidth_hz": self.bandwidth_hz(pp),
             "params": {k: float(v) for k, v in zip(self.names, pp)}}
        d["natural_frequencies_rad_s"] = [f[1] for f in self._factors(pp)]
        d["dampings"] = [f[2] for f in self._factors(pp) if f[0] == "pair"]
        if noise_limit_hz is not None:
            d["noise_limit_hz"] = float(noise_limit_hz)
        return d


def toml_table(tf: TFSpec) -> dict:
    """``{zeros, poles, gain}`` in the design file's roots form (a complex
    pair is one ``[re, im]`` entry for ``re +/- j im``)."""
    def roots(rs):
        out = []
        for r in map(complex, rs):
            if r.imag > 0:
                out.append([float(r.real), float(r.imag)])
            elif r.imag == 0:
                out.append(float(r.real))
        return out

    return {"zeros": roots(tf.zeros), "poles": roots(tf.poles), "gain": float(tf.gain)}


def _polymul(a, b):
    """Product of two coefficient lists (highest power first) whose entries may
    be floats or casadi scalars (``numpy.polymul`` cannot multiply casadi
    symbols). The same loop, in the same order, as the simulator's
    :func:`workbench.sim.mrac.polymul`, so ``A_m`` is bit-identical to what
    the simulator computes; kept here so that the design layer does not import
    the simulator."""
    out = [0.0] * (len(a) + len(b) - 1)
    for i, ai in enumerate(a):
        for j, bj in enumerate(b):
            out[i + j] = out[i + j] + ai * bj
    return out


def _casadi_or_none(p):
    # casadi is heavy and only needed when the parameters are symbolic (the relaxed
    # optimiser): imported here so that loading a design does not import it
    try:
        import casadi as ca
    except ImportError:      # pragma: no cover
        return None
    seq = p if isinstance(p, (list, tuple)) else [p[i] for i in range(p.shape[0])] \
        if hasattr(p, "shape") and not isinstance(p, np.ndarray) else []
    return ca if any(isinstance(x, (ca.SX, ca.MX, ca.DM)) for x in seq) or isinstance(p, (ca.SX, ca.MX)) else None


def _exp_of(p):
    ca = _casadi_or_none(p)
    return ca.exp if ca is not None else math.exp


def check_reference_model(G_m, n, G_f, path="mrac.G_m"):
    """The reference model the RST design of a plant of order ``n`` can follow (Sec. 4); raises
    :class:`~workbench.errors.DesignError` naming ``path``.

    Notes
    -----
    With ``G_big = G_f G_p`` of order ``n_A = n + deg den G_f`` and ``A_m A_o`` of degree
    ``deg A_m + deg A_o``, ``R`` has degree ``n_R = deg A_m - n``: the Diophantine equation
    ``A R + B S = A_m A_o`` (``deg S = n_A - 1``) is uniquely solvable for coprime ``A, B`` when
    ``n_R >= n_A - 1``, i.e. ``deg A_m >= 2 n + deg den G_f - 1``; ``T/R = B_m/(B_p(0) R)`` is
    strictly proper when ``deg B_m < n_R``; both give a relative degree of ``G_m`` at least
    ``n + rel G_f`` (the paper: 4, with ``n = 3``, ``deg A_m = 6``, ``deg B_m = 2``). The plant's
    ``m`` zeros are kept in the closed loop ``G_m B_p(s)/B_p(0)``, whose relative degree
    ``rel G_m - m`` is then at least that of ``G_f G_p`` (``n - m + rel G_f``).
    """
    den_f = len(np.atleast_1d(G_f.den)) - 1
    rel_big = n + G_f.relative_degree
    deg_am, deg_bm = len(np.atleast_1d(G_m.den)) - 1, len(np.atleast_1d(G_m.num)) - 1
    if G_m.relative_degree < rel_big:
        raise DesignError(path, f"the reference model must have relative degree >= {rel_big} (n + that of G_f, "
                                f"Sec. 4); got {G_m.relative_degree}")
    if deg_am < 2 * n + den_f - 1:
        raise DesignError(path, f"the reference model's denominator must have degree >= {2 * n + den_f - 1} "
                                f"(2 n + deg den(G_f) - 1 for a plant of order {n}: the Diophantine equation's "
                                f"R of degree deg A_m - n must reach n_A - 1); got {deg_am}")
    if deg_bm >= deg_am - n:
        raise DesignError(path, f"the reference model's numerator must have degree < {deg_am - n} (T/R strictly "
                                f"proper); got {deg_bm}")


def check_guard_zeros(G_m, zeros, path="supervisor.guard_zeros"):
    """``[supervisor] guard_zeros`` against G_m: the prefilter ``B_m' / B_m`` that moves G_m's zeros to
    ``zeros`` (:func:`workbench.sim.reference.guard_prefilter`) has G_m's zeros as its poles, so they
    must be real and negative (a stable prefilter), and as many as ``zeros`` (a biproper one).

    Raises
    ------
    DesignError
        at ``path``, naming what G_m has.
    """
    old = [complex(z) for z in G_m.zeros]
    if len(zeros) != len(old):
        raise DesignError(path, f"expected as many zeros as [mrac] G_m has ({len(old)}), got {len(zeros)}")
    if any(abs(z.imag) > 0 or not z.real < 0 for z in old):
        raise DesignError(path, f"needs [mrac] G_m's zeros real and negative (the prefilter's poles), got {G_m.zeros}")
