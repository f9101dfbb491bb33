"""Peer problems for tests and benchmarks, apart from the runtime layers: the COMPleib H∞
problems (data in ``problems/data/compleib``, see its README) and textbook examples."""

from workbench.problems.compleib import COMPLEIB_DIR, load_problem, reference
from workbench.problems.examples import skogestad_p325

__all__ = ["COMPLEIB_DIR", "load_problem", "reference", "skogestad_p325"]
