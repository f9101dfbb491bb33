"""Fig. 8: acceleration RMS ratio against disturbance frequency."""

from __future__ import annotations

from dataclasses import replace

from workbench.errors import OK
from workbench.sim.api import simulate_batch
from workbench.sim.metrics import theoretical_I, theoretical_II

__all__ = ["rms_ratio_sweep"]


def rms_ratio_sweep(design, K, scenario, frequencies_hz=None, modes=("mrac", "hinf"), backend="auto"):
    """Converged MRAC and H∞ against Theoretical I (Eq. 18) and II (Eq. 2).

    One sine run per frequency and controller, all frequencies of a
    controller batched side by side.

    Parameters
    ----------
    design : Design
    K : control.StateSpace
        The H∞ controller (as for :func:`workbench.sim.simulate`).
    scenario : Scenario
        Template run (duration, window, initial estimates = truth for a
        converged MRAC); its disturbance is replaced by each sine.
    frequencies_hz : sequence of float, optional
        Default: the template's disturbance frequencies.
    backend : str
        Simulator backend (:func:`workbench.sim.engine.resolve_backend`; default ``"auto"``,
        the compiled step where a C compiler is present; ``"numpy"`` is the reference, which
        steps at about real time).

    Returns
    -------
    (frequencies, ratios, status)
        ``ratios`` maps ``"mrac"``, ``"hinf"``, ``"theoretical_I"``,
        ``"theoretical_II"`` to lists over the frequencies; ``status`` is
        ``"ok"`` or the first failure.
    """
    freqs = list(frequencies_hz if frequencies_hz is not None else scenario.disturbance.frequency_hz)
    scs = [scenario.with_(disturbance=replace(scenario.disturbance, kind="sine", frequency_hz=(f,))) for f in freqs]
    out, status = {}, OK
    for mode in modes:
        rs = simulate_batch(design, scs, K, mode=mode, backend=backend)
        out[mode] = [r.metrics["rms_ratio"] for r in rs]
        bad = [r.status for r in rs if not r.ok]
        if bad and status == OK:
            status = f"{mode}: {bad[0]}"
    out["theoretical_I"] = theoretical_I(design, freqs).tolist()
    out["theoretical_II"] = theoretical_II(design, freqs).tolist()
    return freqs, out, status
