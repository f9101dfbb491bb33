"""Hybrid robust/adaptive control workbench.

Design files (``designs/*.toml``) are loaded by :func:`workbench.design.load`
into frozen, validated objects; :mod:`workbench.interconnect` builds the
generalized plant; :mod:`workbench.hinf` synthesizes and verifies H-infinity
controllers by LMI; :mod:`workbench.reduce` makes them implementable.
"""

__version__ = "0.1.0"
