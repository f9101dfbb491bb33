"""H∞ synthesis and implementation: LMI, ε-regularized Riccati and SB10AD routes; reduction and
discretization. Every controller is verified on the plant it was asked for."""

from workbench.synthesis.strategy import (VERIFY_NORM_RTOL, VERIFY_RESPONSE_RTOL, VERIFY_STABILITY_RTOL, HinfResult,
                                         hinfsyn, hinfsyn_lmi, hinfsyn_riccati, partition_plant)
from workbench.synthesis.implement import (DiscretizationResult, ReductionResult, balanced_reduce,
                                           discretize_controller, reduce_controller, residualize_fast_modes,
                                           stable_unstable_split)

__all__ = ["HinfResult", "hinfsyn", "hinfsyn_lmi", "hinfsyn_riccati", "partition_plant", "VERIFY_NORM_RTOL",
           "VERIFY_RESPONSE_RTOL", "VERIFY_STABILITY_RTOL", "ReductionResult", "DiscretizationResult",
           "reduce_controller", "discretize_controller", "stable_unstable_split", "residualize_fast_modes",
           "balanced_reduce"]
