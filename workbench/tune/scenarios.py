"""Seeded generators of plant-parameter jump scenarios for tuning and validation.

A scenario is plain data, a :class:`~workbench.design.scenarios.ScenarioSpec`,
rebuilt anywhere from ``(tuning spec, job seed, split, index)``: workers get
a design file and these integers, never pickled objects.

Seed streams
------------
Each scenario draws from its own ``numpy.random.SeedSequence(job_seed,
spawn_key=(SPLIT_KEY[split], index))``. The training (key 0) and held-out
(key 1) streams are therefore disjoint by construction: no training index
and no validation index share a spawn key, and tuning only ever asks for
``split="train"``.

What is drawn (ranges from the ``[tuning]`` section, :mod:`workbench.design.tuning`)
-----------------------------------------------------------------------------------
* the number of jumps (uniform integer in ``jumps``), their times (uniform in
  ``jump_time_s``, sorted, at least ``min_gap`` apart when possible) and the
  values (a1, a2, b) after each jump (uniform in the absolute ranges, Eq. 7);
* the base-acceleration disturbance: a sine (frequency uniform in
  ``disturbance_hz``), a multisine (2-4 log-uniform frequencies, random
  amplitudes normalised to the drawn RMS) or band-limited random noise (a
  random sub-band of at least one octave inside ``disturbance_hz``);
* initial estimate errors: each of a1, a2, b multiplied by ``1 ± err`` with
  ``err`` uniform in ``theta0_error`` and a random sign;
* a measurement-noise seed;
* the metric window: ``[tuning] metric_from_s`` to the end when set (transients after the
  jumps count), else the simulator's default (the last ``min(5 s, T/2)``);
* whether the scenario is *outside* (a draw of probability ``outside_share`` from
  a second stream, ``spawn_key=(split, index, 1)``, so that the other draws of a
  scenario do not depend on it): then every jump's (a1, a2, b) is redrawn from
  that stream, log-uniformly in ``outside_range`` x nominal with at least one
  parameter outside the ``a1``/``a2``/``b`` box (the plants the H-infinity
  controller was not designed for; :func:`uncertainty_excess` measures how far
  outside W_Delta's set, Eq. 16, a plant is). Outside scenarios are named
  ``"{split}-{index:04d}-out"``;
* with a ``[tuning] truth`` table, whether the scenario runs a truth
  plant beyond the model (probability ``truth.share``, from a third stream
  ``spawn_key=(split, index, 2)``, so again the other draws do not depend on it)
  and which: one component, its kind uniform in ``truth.kinds``, its parameters
  uniform in their ranges (:class:`~workbench.design.tuning.TruthDraws`); a
  random Delta's seed from that stream.
"""

from __future__ import annotations

import math
from dataclasses import asdict

import numpy as np

from workbench.design.scenarios import DisturbanceSpec, FaultSpec, JumpSpec, ScenarioSpec, TruthComponent, TruthSpec

__all__ = ["SPLIT_KEY", "OUTSIDE_TRIES", "is_outside", "uncertainty_excess", "generate", "generate_set", "to_dict", "from_dict", "to_table", "scenario_key"]

SPLIT_KEY = {"train": 0, "validate": 1}
OUTSIDE_TRIES = 1000    # rejection draws of an outside plant (a draw lands outside with probability >= ~0.5)


def _rng(job_seed: int, split: str, index: int) -> np.random.Generator:
    if split not in SPLIT_KEY:
        raise ValueError(f"split must be one of {sorted(SPLIT_KEY)}, got {split!r}")
    if index < 0:
        raise ValueError(f"scenario index must be >= 0, got {index}")
    ss = np.random.SeedSequence(int(job_seed), spawn_key=(SPLIT_KEY[split], int(index)))
    return np.random.default_rng(ss)


def _disturbance(rng, spec, seed) -> DisturbanceSpec:
    lo, hi = spec.disturbance_hz
    kind = spec.disturbance_kinds[int(rng.integers(len(spec.disturbance_kinds)))]
    rms = float(rng.uniform(*spec.disturbance_rms_m_s2))
    if kind == "sine":
        f = float(rng.uniform(lo, hi))
        return DisturbanceSpec(kind="sine", frequency_hz=(f,), amplitude_m_s2=(rms * math.sqrt(2.0),),
                               rms_m_s2=rms, seed=seed)
    if kind == "multisine":
        n = int(rng.integers(2, 5))
        f = np.sort(np.exp(rng.uniform(math.log(lo), math.log(hi), size=n)))
        a = rng.uniform(0.3, 1.0, size=n)
        a *= rms * math.sqrt(2.0) / math.sqrt(float(np.sum(a ** 2)))  # RMS of the sum = rms
        return DisturbanceSpec(kind="multisine", frequency_hz=tuple(float(x) for x in f),
                               amplitude_m_s2=tuple(float(x) for x in a), rms_m_s2=rms, seed=seed)
    # band-limited random: a sub-band of >= one octave (or the whole band if narrower)
    if hi / lo <= 2.0:
        band = (lo, hi)
    else:
        f_lo = float(math.exp(rng.uniform(math.log(lo), math.log(hi / 2.0))))
        f_hi = float(math.exp(rng.uniform(math.log(2.0 * f_lo), math.log(hi))))
        band = (f_lo, min(f_hi, hi))
    return DisturbanceSpec(kind="random", band_hz=band, rms_m_s2=rms, seed=seed)


def _outside_rng(job_seed: int, split: str, index: int) -> np.random.Generator:
    ss = np.random.SeedSequence(int(job_seed), spawn_key=(SPLIT_KEY[split], int(index), 1))
    return np.random.default_rng(ss)


def _outside_theta(rng, spec, plant) -> tuple:
    phys = tuple(getattr(spec, "physical_ranges", ()))
    nom = np.asarray(plant.theta, dtype=float)          # (a1, a2, b), or a [plant.model]'s parameters
    box = np.array(phys if phys else (spec.a1_range, spec.a2_range, spec.b_range), dtype=float)
    lo, hi = math.log(spec.outside_range[0]), math.log(spec.outside_range[1])
    th = nom
    for _ in range(OUTSIDE_TRIES):
        th = nom * np.exp(rng.uniform(lo, hi, size=nom.size))
        if np.any((th < box[:, 0]) | (th > box[:, 1])):
            break
    return tuple(float(x) for x in th)


def _truth(job_seed: int, split: str, index: int, draws) -> TruthSpec | None:
    """The truth plant of a scenario (or None), from its own stream ``(split, index, 2)``."""
    rng = np.random.default_rng(np.random.SeedSequence(int(job_seed), spawn_key=(SPLIT_KEY[split], int(index), 2)))
    if not rng.uniform() < draws.share:
        return None
    kind = draws.kinds[int(rng.integers(len(draws.kinds)))]
    u = lambda r: float(rng.uniform(*r))  # noqa: E731
    if kind == "random":
        c = TruthComponent(kind="random", delta_scale=u(draws.delta_scale),
                           order=int(rng.integers(draws.order[0], draws.order[1] + 1)),
                           seed=int(rng.integers(0, 2 ** 31 - 1)))
    elif kind == "valve":
        c = TruthComponent(kind="valve", bandwidth_hz=u(draws.valve_bandwidth_hz), damping=u(draws.valve_damping))
    elif kind == "delay":
        c = TruthComponent(kind="delay", delay_s=u(draws.delay_s), pade_order=draws.pade_order)
    else:
        c = TruthComponent(kind="mode", frequency_hz=u(draws.mode_frequency_hz), damping=u(draws.mode_damping),
                           gain=u(draws.mode_gain))
    return TruthSpec(components=(c,))


def is_outside(sc) -> bool:
    """Whether a generated scenario's jumps were drawn outside the plant box."""
    return str(sc.name).endswith("-out")


def uncertainty_excess(design, theta, n: int = 400) -> float:
    """nu = max_w |G_theta(jw) / G_nom(jw) - 1| / |W_Delta(jw)| over 0.1..1e4 rad/s.

    The H-infinity controller is designed for G = G_nom (1 + W_Delta Delta),
    |Delta| <= 1 (Eq. 16, input multiplicative): nu <= 1 is inside that set.
    ``theta = (a1, a2, b)`` of Eq. 7; G_nom is the design's [plant] (the common
    integrator cancels)."""
    pl, W = design.plant, design.weights.W_Delta
    s = 1j * np.logspace(-1, 4, n)
    if pl.model is not None:        # a [plant.model]: theta its physical parameters
        Ap, Bp, _ = pl.model.polynomials(theta)
        A0, B0, _ = pl.model.polynomials(pl.model.nominal)
        rel = (np.polyval(Bp, s) * np.polyval(A0, s)) / (np.polyval(B0, s) * np.polyval(Ap, s)) - 1.0
    else:
        a1, a2, b = (float(x) for x in theta)
        rel = (b / pl.b) * (s ** 2 + pl.a1 * s + pl.a2) / (s ** 2 + a1 * s + a2) - 1.0
    w = float(W.gain) * np.prod([s - complex(z) for z in W.zeros], axis=0) / np.prod(
        [s - complex(p) for p in W.poles], axis=0)
    return float(np.max(np.abs(rel) / np.abs(w)))


def generate(spec, plant, job_seed: int, split: str, index: int, *, min_gap_s: float | None = None
             ) -> ScenarioSpec:
    """Build one scenario deterministically from its seeds.

    Parameters
    ----------
    spec : workbench.design.tuning.TuningSpec
        Ranges, durations and counts.
    plant : workbench.design.PlantSpec
        Nominal a1, a2, b (the values before the first jump and the centre
        of the initial-estimate errors).
    job_seed : int
        Seed of the whole job.
    split : {"train", "validate"}
        Which stream; the two are disjoint (see the module docstring).
    index : int
        Index within the split.
    min_gap_s : float, optional
        Minimum spacing of successive jumps (default: the lower end of the
        candidate windowing periods, ``spec.t_p_range[0]``); dropped when
        the jump-time range is too short to honour it.

    Returns
    -------
    ScenarioSpec
        Named ``"{split}-{index:04d}"``, ``mode="hybrid"``, ``bumpless`` from ``[tuning] bumpless`` (default on).
    """
    rng = _rng(job_seed, split, index)
    seeds = rng.integers(0, 2 ** 31 - 1, size=2)
    n_jumps = int(rng.integers(spec.jumps[0], spec.jumps[1] + 1))
    t_lo, t_hi = spec.jump_time_s
    gap = spec.t_p_range[0] if min_gap_s is None else float(min_gap_s)
    if n_jumps > 1 and (t_hi - t_lo) < gap * (n_jumps - 1):
        gap = 0.0
    # draw sorted times with spacing >= gap: sample in the shrunk interval, then spread
    u = np.sort(rng.uniform(t_lo, t_hi - gap * max(n_jumps - 1, 0), size=n_jumps))
    times = u + gap * np.arange(n_jumps)
    jumps = []
    phys = tuple(getattr(spec, "physical_ranges", ()))
    for t in times:
        if phys:        # a [plant.model]: its physical parameters, uniform in the [tuning] ranges
            jumps.append(JumpSpec(float(t), math.nan, math.nan, math.nan,
                                  tuple(float(rng.uniform(lo, hi)) for lo, hi in phys)))
            continue
        a1 = float(rng.uniform(*spec.a1_range))
        a2 = float(rng.uniform(*spec.a2_range))
        b = float(rng.uniform(*spec.b_range))
        jumps.append(JumpSpec(time_s=float(t), a1=a1, a2=a2, b=b))
    k = len(phys) if phys else 3
    err = rng.uniform(*spec.theta0_error, size=k) * rng.choice([-1.0, 1.0], size=k)
    theta0 = tuple(float(v) for v in np.asarray(plant.theta, float) * (1.0 + err))
    dist = _disturbance(rng, spec, int(seeds[0]))
    name = f"{split}-{index:04d}"
    share = float(getattr(spec, "outside_share", 0.0))
    if share > 0 and jumps:
        orng = _outside_rng(job_seed, split, index)
        if orng.uniform() < share:
            name += "-out"
            if phys:
                nan = math.nan
                jumps = [JumpSpec(j.time_s, nan, nan, nan, _outside_theta(orng, spec, plant)) for j in jumps]
            else:
                jumps = [JumpSpec(time_s=j.time_s, **dict(zip(("a1", "a2", "b"), _outside_theta(orng, spec, plant))))
                         for j in jumps]
    draws = getattr(spec, "truth", None)
    truth = _truth(job_seed, split, index, draws) if draws is not None and draws.share > 0 else None
    if truth is not None:
        truth = TruthSpec(truth.components, name=name)      # named like the scenario (as in a design file)
    return ScenarioSpec(
        name=name, duration_s=float(spec.duration_s), step_s=float(spec.step_s),
        mode="hybrid", bumpless=bool(getattr(spec, "bumpless", True)), disturbance=dist, jumps=tuple(jumps), theta0=theta0,
        noise_seed=int(seeds[1]), metric_window_s=_window(spec), saturation=True, truth=truth,
    )


def _window(spec):
    """``[tuning] metric_from_s``: the RMS from then to the end (None: the simulator's default)."""
    m = getattr(spec, "metric_from_s", None)
    return None if m is None else (float(m), float(spec.duration_s))


def generate_set(spec, plant, job_seed: int, split: str, n: int | None = None) -> list:
    """The first ``n`` scenarios of a split (default: ``spec.train`` or ``spec.validate``)."""
    if n is None:
        n = spec.train if split == "train" else spec.validate
    return [generate(spec, plant, job_seed, split, i) for i in range(n)]


def scenario_key(sc: ScenarioSpec) -> tuple:
    """A hashable content key (everything but the name), to compare scenarios."""
    d = to_dict(sc)
    d.pop("name")
    # a [plant.model]'s jump: its parameters as "values" (the parser takes them for such a plant)
    d["jumps"] = [{k: v for k, v in j.items() if not (j.get("values") and k in ("a1", "a2", "b"))} for j in d["jumps"]]
    return _freeze(d)


def _freeze(x):
    if isinstance(x, dict):
        return tuple(sorted((k, _freeze(v)) for k, v in x.items()))
    if isinstance(x, (list, tuple)):
        return tuple(_freeze(v) for v in x)
    return x


def to_dict(sc: ScenarioSpec) -> dict:
    """Plain JSON-safe dict of a scenario (round-trips through :func:`from_dict`)."""
    d = asdict(sc)
    d["disturbance"] = {k: list(v) if isinstance(v, tuple) else v for k, v in d["disturbance"].items()}
    # a template plant's jump has the dict (and content key) it had before [plant.model] jumps existed
    d["jumps"] = [{k: (list(v) if k == "values" else v) for k, v in j.items() if not (k == "values" and not v)}
                  for j in d["jumps"]]
    if "faults" in d:
        d["faults"] = [dict(f) for f in d["faults"]]
    d["theta0"] = None if sc.theta0 is None else list(sc.theta0)
    d["metric_window_s"] = None if sc.metric_window_s is None else list(sc.metric_window_s)
    # a scenario without a truth plant has the dict (and content key) it had before truth plants existed
    d.pop("truth", None)
    if sc.truth is not None:
        d["truth"] = {"name": sc.truth.name, "components": [c.describe() for c in sc.truth.components]}
    return d


def from_dict(d: dict) -> ScenarioSpec:
    """Inverse of :func:`to_dict`."""
    dist = DisturbanceSpec(**{k: tuple(v) if isinstance(v, list) else v for k, v in d["disturbance"].items()})
    jumps = tuple(JumpSpec(**{k: (tuple(v) if k == "values" else v) for k, v in j.items()}) for j in d.get("jumps", ()))
    rest = {k: v for k, v in d.items() if k not in ("disturbance", "jumps", "faults", "truth")}
    for k in ("theta0", "metric_window_s"):
        if rest.get(k) is not None:
            rest[k] = tuple(rest[k])
    if d.get("faults"):
        rest["faults"] = tuple(FaultSpec(**f) for f in d["faults"])
    if d.get("truth") is not None:
        rest["truth"] = TruthSpec(components=tuple(_component(c) for c in d["truth"]["components"]),
                                  name=d["truth"].get("name", ""))
    return ScenarioSpec(disturbance=dist, jumps=jumps, **rest)


def _component(c: dict) -> TruthComponent:
    """A :class:`TruthComponent` from its :meth:`~TruthComponent.describe` dict."""
    kw = {}
    for k, v in c.items():
        if k in ("A", "B", "C", "D"):
            v = tuple(tuple(float(x) for x in r) for r in v)
        elif isinstance(v, list):
            v = tuple(v)
        kw[k] = v
    return TruthComponent(**kw)


def to_table(sc: ScenarioSpec, as_dict: dict | None = None) -> dict:
    """The ``[scenarios.NAME]`` table of a scenario (TOML-safe: no ``None``),
    accepted by :func:`workbench.design.scenarios.parse_scenario`. ``as_dict``: the scenario's
    :func:`to_dict` when the caller has it already (read, not changed)."""
    d = dict(to_dict(sc) if as_dict is None else as_dict)
    d.pop("name")
    # a [plant.model]'s jump: its parameters as "values" (the parser takes them for such a plant)
    d["jumps"] = [{k: v for k, v in j.items() if not (j.get("values") and k in ("a1", "a2", "b"))} for j in d["jumps"]]
    if not d.get("faults"):
        d.pop("faults", None)
    if d.get("truth") is not None:
        d["truth"] = d["truth"]["components"]      # the [scenarios.NAME] form: a list of component tables
    return {k: v for k, v in d.items() if v is not None}
