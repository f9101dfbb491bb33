"""Simulation scenarios: built directly in Python or from a
design's named :class:`~workbench.design.scenarios.ScenarioSpec`, and the
seeded exogenous signals they define."""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from workbench.errors import ScenarioError
from workbench.design.scenarios import DisturbanceSpec, EnvironmentSpec, FaultSpec, JumpSpec, ScenarioSpec, TruthSpec

__all__ = ["Scenario", "exogenous"]


@dataclass(frozen=True)
class Scenario:
    """One simulation run's conditions.

    Parameters
    ----------
    duration_s, step_s : run length and integration step (s).
    disturbance : base acceleration (``DisturbanceSpec``: sine, multisine,
        random band-limited, sweep), m/s^2.
    jumps : plant-parameter jumps (``JumpSpec``), applied at the first step
        at or after ``time_s``.
    theta0 : initial estimates ``[a1, a2, b]``; ``None`` = the design's nominal.
    noise_seed : seed of the LVDT / accelerometer / bearing noise streams.
    environment : sensor noise and bearing disturbance levels.
    faults : sensor faults (``FaultSpec``: NaN or dropped samples).
    metric_window_s : ``(start, end)`` of the RMS-ratio window; ``None`` =
        the last ``min(5 s, duration/2)``.
    saturation : amplifier saturation and valve rate limit on/off.
    mode, bumpless : defaults for :func:`~workbench.sim.simulate`.
    truth : a plant beyond the model (``TruthSpec``, :mod:`workbench.sim.truth`);
        ``None``: the model plant of Eq. 7.
    """

    duration_s: float
    step_s: float = 5.0e-4
    disturbance: DisturbanceSpec = field(default_factory=DisturbanceSpec)
    jumps: tuple = ()
    theta0: tuple | None = None
    noise_seed: int = 0
    environment: EnvironmentSpec = field(default_factory=EnvironmentSpec)
    faults: tuple = ()
    metric_window_s: tuple | None = None
    saturation: bool = True
    mode: str = "hybrid"
    bumpless: bool = True
    name: str = "scenario"
    truth: TruthSpec | None = None

    def __post_init__(self):
        if not (self.step_s > 0 and math.isfinite(self.step_s)):
            raise ScenarioError(f"step_s must be a positive number of seconds, got {self.step_s}")
        if not (self.duration_s > 0 and math.isfinite(self.duration_s)):
            raise ScenarioError(f"duration_s must be positive, got {self.duration_s}")
        if self.step_s > self.duration_s:
            raise ScenarioError(f"step_s {self.step_s} s is longer than duration_s {self.duration_s} s")
        for i, j in enumerate(self.jumps):
            if not (0 <= j.time_s < self.duration_s):
                raise ScenarioError(f"jumps[{i}].time_s = {j.time_s} s is outside the scenario's duration "
                                    f"[0, {self.duration_s}) s")
        for i, f in enumerate(self.faults):
            if not (0 <= f.time_s < self.duration_s):
                raise ScenarioError(f"faults[{i}].time_s = {f.time_s} s is outside the scenario's duration")
        if self.metric_window_s is not None:
            a, b = self.metric_window_s
            if not (0 <= a < b <= self.duration_s):
                raise ScenarioError(f"metric_window_s {self.metric_window_s} is not inside [0, {self.duration_s}]")

    @property
    def n_steps(self) -> int:
        return int(round(self.duration_s / self.step_s))

    @property
    def window(self):
        if self.metric_window_s is not None:
            return tuple(self.metric_window_s)
        return (self.duration_s - min(5.0, self.duration_s / 2), self.duration_s)

    @classmethod
    def from_spec(cls, spec: ScenarioSpec, environment: EnvironmentSpec | None = None, **overrides):
        """Build from a design's ``[scenarios.NAME]`` entry."""
        kw = dict(duration_s=spec.duration_s, step_s=spec.step_s, disturbance=spec.disturbance,
                  jumps=tuple(spec.jumps), theta0=spec.theta0, noise_seed=spec.noise_seed,
                  metric_window_s=spec.metric_window_s, saturation=spec.saturation, mode=spec.mode,
                  bumpless=spec.bumpless, name=spec.name, faults=tuple(getattr(spec, "faults", ())),
                  truth=getattr(spec, "truth", None),
                  environment=environment or EnvironmentSpec())
        kw.update(overrides)
        return cls(**kw)

    @classmethod
    def from_design(cls, design, name: str, **overrides):
        """The design's scenario ``name`` with the design's ``[environment]``."""
        if name not in design.scenarios:
            raise ScenarioError(f"scenarios.{name}: no such scenario in the design; "
                                f"available: {sorted(design.scenarios)}")
        return cls.from_spec(design.scenarios[name], design.extra.get("environment"), **overrides)

    def with_(self, **kw) -> "Scenario":
        return replace(self, **kw)


def _band_noise(rng, n, h, band, rms):
    """Band-limited Gaussian noise (FFT mask), scaled to ``rms``; returns
    the signal and its second derivative (spectral)."""
    w = rng.standard_normal(n)
    W = np.fft.rfft(w)
    f = np.fft.rfftfreq(n, h)
    W[(f < band[0]) | (f > band[1])] = 0.0
    x = np.fft.irfft(W, n)
    s = np.sqrt(np.mean(x ** 2))
    if s == 0:
        return np.zeros(n), np.zeros(n)
    k = rms / s
    xdd = np.fft.irfft(W * -(2 * np.pi * f) ** 2, n)
    return x * k, xdd * k


def base_acceleration(dist: DisturbanceSpec, t, h):
    """z''(t) of the disturbance generator (m/s^2)."""
    n = t.size
    if dist.kind in ("sine", "multisine"):
        f = np.asarray(dist.frequency_hz, float)
        a = np.broadcast_to(np.asarray(dist.amplitude_m_s2, float), f.shape)
        if dist.kind == "sine":
            f, a = f[:1], a[:1]
        return np.sum(a[:, None] * np.sin(2 * np.pi * f[:, None] * t[None, :]), axis=0)
    if dist.kind == "random":
        rng = np.random.default_rng(dist.seed)
        return _band_noise(rng, n, h, dist.band_hz, dist.rms_m_s2)[0]
    if dist.kind == "sweep":
        f0, f1 = dist.band_hz
        T = t[-1] + h
        ph = 2 * np.pi * f0 * T / math.log(f1 / f0) * (np.exp(t / T * math.log(f1 / f0)) - 1)
        return float(dist.amplitude_m_s2[0]) * np.sin(ph)
    raise ScenarioError(f"unknown disturbance kind {dist.kind!r}")


_SHARED: dict = {}     # (kind, N, m) -> a read-only signal many scenarios share (exogenous)


def _shared(kind, N, m=0):
    """A read-only array of ``N`` steps that every scenario of that length shares: ``"ones"``,
    ``"zeros"`` or ``"win_end"`` (1 on the last step of each window of ``m`` steps). A batch's
    scenarios then read one copy (the compiled library streams every signal of every row at
    each step: fewer distinct arrays stay in the cache), and no scenario allocates and fills
    them. Read-only: a scenario that needs its own (a fault) copies it."""
    key = (kind, int(N), int(m))
    a = _SHARED.get(key)
    if a is None:
        if len(_SHARED) > 64:
            _SHARED.clear()
        a = np.ones(N) if kind == "ones" else np.zeros(N)
        if kind == "win_end":
            a[m - 1::m] = 1.0
        a.flags.writeable = False
        _SHARED[key] = a
    return a


def exogenous(sc: Scenario, t_p: float) -> dict:
    """Per-step exogenous signals of one scenario (arrays of length N).

    Keys: ``zdd`` base acceleration, ``n1``/``n2`` LVDT/accelerometer noise
    (0 where faulted), ``ok1``/``ok2`` sample-valid indicators, ``bear``/
    ``bear_acc`` bearing disturbance position and its acceleration,
    ``win_end`` supervisor window ends (Eq. 19). The constant ones (all-valid indicators,
    no bearing disturbance, the window ends) are read-only arrays shared by the scenarios of
    one length (:func:`_shared`).
    """
    N, h = sc.n_steps, sc.step_s
    m = t_p / h
    if abs(m - round(m)) > 1e-6 or round(m) < 2:
        raise ScenarioError(f"the supervisor window t_p = {t_p} s must be an integer multiple (>= 2) of "
                            f"the step {h} s")
    m = int(round(m))
    t = np.arange(N) * h
    env = sc.environment
    ss = np.random.SeedSequence(sc.noise_seed)
    r1, r2, r3 = (np.random.default_rng(s) for s in ss.spawn(3))
    ex = {
        "zdd": base_acceleration(sc.disturbance, t, h),
        "n1": env.lvdt_noise_std_m * r1.standard_normal(N),
        "n2": env.accel_noise_std_m_s2 * r2.standard_normal(N),
        "ok1": _shared("ones", N), "ok2": _shared("ones", N),
    }
    if env.bearing_disturbance_std_m > 0:
        ex["bear"], ex["bear_acc"] = _band_noise(r3, N, h, (0.5, 20.0), env.bearing_disturbance_std_m)
    else:
        ex["bear"], ex["bear_acc"] = _shared("zeros", N), _shared("zeros", N)

    def own(key):                   # the scenario's own copy of a shared indicator, to write into
        if not ex[key].flags.writeable:
            ex[key] = ex[key].copy()
        return ex[key]

    for f in sc.faults:
        k0 = int(math.ceil(f.time_s / h - 1e-9))
        k1 = max(k0 + 1, int(math.ceil((f.time_s + f.duration_s) / h - 1e-9)))
        key = "ok1" if f.sensor == "lvdt" else "ok2"
        if f.kind == "nan":
            # a NaN in the stream: detected (not a number) and treated as a lost sample
            ex["n1" if f.sensor == "lvdt" else "n2"][k0:k1] = np.nan
        own(key)[k0:k1] = 0.0
    for k in ("n1", "n2"):
        bad = ~np.isfinite(ex[k])
        if bad.any():
            own("ok1" if k == "n1" else "ok2")[bad] = 0.0
            ex[k][bad] = 0.0
    ex["win_end"] = _shared("win_end", N, m)
    return ex
