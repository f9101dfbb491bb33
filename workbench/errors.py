"""Exceptions shared by the whole workbench.

User mistakes raise subclasses of :class:`ValueError` / :class:`TypeError`
(as python-control does) so that callers can catch them in the ordinary
way; solver trouble is *not* an exception but a status on a result object
(see :class:`workbench.hinf.HinfResult`).
"""

from __future__ import annotations


class WorkbenchError(Exception):
    """Base class of every error the workbench raises on purpose."""


class DesignError(WorkbenchError, ValueError):
    """A design file (or a value in it) is invalid.

    Parameters
    ----------
    path : str
        Dotted key path of the offending entry, e.g. ``"weights.W_p.den"``.
    message : str
        What was expected, phrased so the user knows what to change.
    """

    def __init__(self, path: str, message: str):
        self.path = path
        self.reason = message
        super().__init__(f"{path}: {message}" if path else message)


class SystemShapeError(WorkbenchError, ValueError):
    """A system or matrix handed to a numerical routine has the wrong shape,
    or violates a structural assumption (properness, stability, ...)."""


class ScenarioError(WorkbenchError, ValueError):
    """A simulation scenario is invalid (step, duration, jumps, ...)."""
