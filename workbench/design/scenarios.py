"""Schemas of the design file's ``[environment]`` and ``[scenarios.NAME]``
sections: plain, frozen data that the simulator consumes.

This module is data only (no simulation code) so that the design layer can
validate a whole file without importing the simulator.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from workbench.errors import DesignError
from workbench.design.schema import join, number, string, table

__all__ = ["EnvironmentSpec", "DisturbanceSpec", "JumpSpec", "FaultSpec", "ScenarioSpec",
           "parse_environment", "parse_scenarios", "parse_scenario"]

MODES = ("hybrid", "hinf", "mrac")
DISTURBANCE_KINDS = ("sine", "multisine", "random", "sweep")


@dataclass(frozen=True)
class EnvironmentSpec:
    """Sensors and disturbances of the test bed (none of these values is in
    the paper; they are stated choices)."""

    lvdt_noise_std_m: float = 1.0e-7
    accel_noise_std_m_s2: float = 1.0e-3
    bearing_disturbance_std_m: float = 0.0
    # scenarios the synthesis pipeline's validate_controller runs by default
    validation_scenarios: tuple = ("fig14", "jump")


@dataclass(frozen=True)
class DisturbanceSpec:
    """Base acceleration z̈(t) from the disturbance generator (1-20 Hz)."""

    kind: str = "sine"
    frequency_hz: tuple = (10.0,)
    amplitude_m_s2: tuple = (1.0,)
    band_hz: tuple = (1.0, 20.0)
    rms_m_s2: float = 1.0
    seed: int = 0


@dataclass(frozen=True)
class JumpSpec:
    """At ``time_s`` the plant parameters become (a1, a2, b) (Eq. 7)."""

    time_s: float
    a1: float
    a2: float
    b: float


@dataclass(frozen=True)
class FaultSpec:
    """A sensor fault: from ``time_s`` for ``duration_s`` the ``sensor``
    (``"lvdt"`` or ``"accel"``) delivers NaN (``kind = "nan"``) or no sample
    (``kind = "drop"``)."""

    time_s: float
    sensor: str = "lvdt"
    kind: str = "nan"
    duration_s: float = 0.0


SENSORS = ("lvdt", "accel")
FAULT_KINDS = ("nan", "drop")


@dataclass(frozen=True)
class ScenarioSpec:
    """One named simulation scenario."""

    name: str
    duration_s: float
    step_s: float = 1.0e-4
    mode: str = "hybrid"
    bumpless: bool = True
    disturbance: DisturbanceSpec = field(default_factory=DisturbanceSpec)
    jumps: tuple = ()
    theta0: tuple | None = None      # initial estimates [a1, a2, b]; None = nominal
    noise_seed: int = 0
    metric_window_s: tuple | None = None
    saturation: bool = True
    faults: tuple = ()


def _bool(raw, path) -> bool:
    if not isinstance(raw, bool):
        raise DesignError(path, f"expected true or false, got {raw!r}")
    return raw


def _int(raw, path, nonneg=True) -> int:
    if isinstance(raw, bool) or not isinstance(raw, int):
        raise DesignError(path, f"expected an integer, got {raw!r}")
    if nonneg and raw < 0:
        raise DesignError(path, f"expected a non-negative integer, got {raw}")
    return raw


def _numbers(raw, path, *, positive=False, n=None) -> tuple:
    if isinstance(raw, (int, float)) and not isinstance(raw, bool):
        raw = [raw]
    if not isinstance(raw, list) or not raw:
        raise DesignError(path, "expected a number or a non-empty list of numbers")
    if n is not None and len(raw) != n:
        raise DesignError(path, f"expected {n} numbers, got {len(raw)}")
    return tuple(number(x, f"{path}[{i}]", positive=positive) for i, x in enumerate(raw))


def parse_environment(raw, path, design_parts=None) -> EnvironmentSpec:
    t = table(raw, path, optional=("lvdt_noise_std_m", "accel_noise_std_m_s2", "bearing_disturbance_std_m",
                                   "validation_scenarios"))
    kw = {k: number(v, join(path, k), nonneg=True) for k, v in t.items() if k != "validation_scenarios"}
    if "validation_scenarios" in t:
        vp = join(path, "validation_scenarios")
        v = t["validation_scenarios"]
        if not isinstance(v, list) or not v:
            raise DesignError(vp, "expected a non-empty list of scenario names")
        kw["validation_scenarios"] = tuple(string(x, f"{vp}[{i}]") for i, x in enumerate(v))
    return EnvironmentSpec(**kw)


def _disturbance(raw, path) -> DisturbanceSpec:
    t = table(raw, path, required=("kind",),
              optional=("frequency_hz", "amplitude_m_s2", "band_hz", "rms_m_s2", "seed"))
    kind = string(t["kind"], join(path, "kind"), DISTURBANCE_KINDS)
    d = DisturbanceSpec()
    f = _numbers(t.get("frequency_hz", list(d.frequency_hz)), join(path, "frequency_hz"), positive=True)
    a = _numbers(t.get("amplitude_m_s2", list(d.amplitude_m_s2)), join(path, "amplitude_m_s2"), positive=True)
    if kind in ("multisine",) and len(a) not in (1, len(f)):
        raise DesignError(join(path, "amplitude_m_s2"), f"expected 1 or {len(f)} amplitudes (one per frequency), got {len(a)}")
    band = _numbers(t.get("band_hz", list(d.band_hz)), join(path, "band_hz"), positive=True, n=2)
    if not band[0] < band[1]:
        raise DesignError(join(path, "band_hz"), f"expected [low, high] with low < high, got {list(band)}")
    return DisturbanceSpec(kind=kind, frequency_hz=f, amplitude_m_s2=a, band_hz=band,
                           rms_m_s2=number(t.get("rms_m_s2", d.rms_m_s2), join(path, "rms_m_s2"), positive=True),
                           seed=_int(t.get("seed", 0), join(path, "seed")))


def parse_scenario(raw, path, name) -> ScenarioSpec:
    """Validate one ``[scenarios.NAME]`` table."""
    t = table(raw, path, required=("duration_s",),
              optional=("step_s", "mode", "bumpless", "disturbance", "jumps", "theta0", "noise_seed",
                        "metric_window_s", "saturation", "faults"))
    dur = number(t["duration_s"], join(path, "duration_s"), positive=True)
    step = number(t.get("step_s", 1e-4), join(path, "step_s"), positive=True)
    if step > dur:
        raise DesignError(join(path, "step_s"), f"step {step} s is longer than the duration {dur} s")
    jumps = []
    jraw = t.get("jumps", [])
    if not isinstance(jraw, list):
        raise DesignError(join(path, "jumps"), "expected a list of {time_s, a1, a2, b} tables")
    for i, j in enumerate(jraw):
        jp = f"{join(path, 'jumps')}[{i}]"
        jt = table(j, jp, required=("time_s", "a1", "a2", "b"))
        ts = number(jt["time_s"], join(jp, "time_s"), nonneg=True)
        if ts >= dur:
            raise DesignError(join(jp, "time_s"), f"jump at {ts} s is outside the scenario's duration {dur} s")
        b = number(jt["b"], join(jp, "b"))
        if b == 0:
            raise DesignError(join(jp, "b"), "b must be non-zero")
        jumps.append(JumpSpec(ts, number(jt["a1"], join(jp, "a1"), positive=True),
                              number(jt["a2"], join(jp, "a2"), positive=True), b))
    faults = []
    fraw = t.get("faults", [])
    if not isinstance(fraw, list):
        raise DesignError(join(path, "faults"), "expected a list of {time_s, sensor, kind, duration_s} tables")
    for i, f in enumerate(fraw):
        fp = f"{join(path, 'faults')}[{i}]"
        ft = table(f, fp, required=("time_s",), optional=("sensor", "kind", "duration_s"))
        ts = number(ft["time_s"], join(fp, "time_s"), nonneg=True)
        if ts >= dur:
            raise DesignError(join(fp, "time_s"), f"fault at {ts} s is outside the scenario's duration {dur} s")
        faults.append(FaultSpec(ts, string(ft.get("sensor", "lvdt"), join(fp, "sensor"), SENSORS),
                                string(ft.get("kind", "nan"), join(fp, "kind"), FAULT_KINDS),
                                number(ft.get("duration_s", 0.0), join(fp, "duration_s"), nonneg=True)))
    theta0 = t.get("theta0")
    if theta0 is not None:
        theta0 = _numbers(theta0, join(path, "theta0"), n=3)
    win = t.get("metric_window_s")
    if win is not None:
        win = _numbers(win, join(path, "metric_window_s"), n=2)
        if not (0 <= win[0] < win[1] <= dur):
            raise DesignError(join(path, "metric_window_s"), f"expected 0 <= start < end <= duration ({dur} s), got {list(win)}")
    return ScenarioSpec(
        name=name, duration_s=dur, step_s=step,
        mode=string(t.get("mode", "hybrid"), join(path, "mode"), MODES),
        bumpless=_bool(t.get("bumpless", True), join(path, "bumpless")),
        disturbance=_disturbance(t.get("disturbance", {"kind": "sine"}), join(path, "disturbance")),
        jumps=tuple(sorted(jumps, key=lambda j: j.time_s)), theta0=theta0,
        noise_seed=_int(t.get("noise_seed", 0), join(path, "noise_seed")),
        metric_window_s=win,
        saturation=_bool(t.get("saturation", True), join(path, "saturation")),
        faults=tuple(faults),
    )


def parse_scenarios(raw, path, design_parts=None) -> dict:
    if not isinstance(raw, dict):
        raise DesignError(path, "expected tables [scenarios.NAME]")
    return {name: parse_scenario(v, join(path, name), name) for name, v in raw.items()}

