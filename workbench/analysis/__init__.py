"""Robustness analysis: μ bounds, μ-synthesis by D-K iteration, loop margins, and the numbers of
``report.json``."""

from workbench.analysis.dk import DKIteration, DKResult, DScaleFit, dk_iteration, fit_dscale
from workbench.analysis.margins import (DiskMargin, LoopMargins, RobustReport, break_loop, classical_margins,
                                        disk_margin, loop_margins, robust_report)
from workbench.analysis.mu import Block, BlockStructure, MuResult, as_block_structure, mu_bounds, mu_upper_lmi
from workbench.analysis.report import PAPER_MU_PEAK, analyze, dk_report, plant_input_loop

__all__ = ["Block", "BlockStructure", "as_block_structure", "MuResult", "mu_bounds", "mu_upper_lmi",
           "DScaleFit", "fit_dscale", "DKIteration", "DKResult", "dk_iteration", "LoopMargins", "loop_margins",
           "classical_margins", "break_loop", "disk_margin", "DiskMargin", "RobustReport", "robust_report",
           "analyze", "dk_report", "plant_input_loop", "PAPER_MU_PEAK"]
