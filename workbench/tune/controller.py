"""The H-infinity controller a tuning job simulates with.

Tuning changes the supervisor (Sec. 6.1) and the MRAC's reference model
(Eq. 9), never the H-infinity controller: it is synthesized once per job by
the pipeline (:func:`workbench.pipeline.run`, the same route as ``python -m
workbench.synthesize``) and shipped to the workers as matrices
(:func:`workbench.artefacts.statespace_to_dict`), so that no worker runs an
LMI solver.
"""

from __future__ import annotations

from workbench import pipeline
from workbench.artefacts import statespace_from_dict, statespace_to_dict
from workbench.errors import JobFailed
from workbench.sim.hinf_ctrl import builtin_controller

__all__ = ["controller_dict", "controller_or_builtin"]


def controller_dict(design) -> dict:
    """The design's implementable H-infinity controller as a task payload dict.

    Parameters
    ----------
    design : Design

    Returns
    -------
    dict
        :func:`~workbench.artefacts.statespace_to_dict` of ``K_implementable``.

    Raises
    ------
    JobFailed
        The synthesis raised or gave no implementable controller.
    """
    try:
        res = pipeline.run(design, riccati=False, analysis=False, validate=False)
    except Exception as exc:  # noqa: BLE001 - any synthesis failure ends the job with its reason
        raise JobFailed(f"H-infinity synthesis failed: {type(exc).__name__}: {exc}") from exc
    K = res.K_implementable
    if getattr(res, "exit_code", 0) != 0 or K is None:
        raise JobFailed(f"H-infinity synthesis failed: {getattr(res, 'failure', '') or 'no implementable controller'}")
    return statespace_to_dict(K)


def controller_or_builtin(design, log=print) -> tuple:
    """``(K, source)``: the job's controller (:func:`controller_dict`) or, when
    the synthesis fails, the simulator's built-in stand-in (logged)."""
    try:
        return statespace_from_dict(controller_dict(design)), "pipeline (as the job's workers)"
    except Exception as exc:  # noqa: BLE001 - the relaxed optimiser can still run on the stand-in
        log(f"relaxed optimizer: H-inf synthesis failed ({type(exc).__name__}: {exc}); builtin stand-in")
        return builtin_controller(design), "builtin stand-in"
