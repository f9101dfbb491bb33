"""Linear time-invariant tools shared by every later layer.

Modules
-------
realize
    :class:`TFSpec` (zeros, poles, gain) and well-conditioned realizations (sections of order
    at most 2, balanced).
freq
    The one frequency response (``C (sI − A)^{-1} B + D`` over a grid) and the default grid.
norms
    H∞ norm, lower LFT, stability tests, response accuracy: the verification tools.
"""

from workbench.lti.freq import default_grid, frequency_response, resonances, transfer_matrix
from workbench.lti.norms import (IllPosedInterconnectionError, NormResult, hinf_norm, is_stable, lft_lower,
                                 max_real_pole, response_accuracy, ss_data)
from workbench.lti.realize import TFSpec, gramian_factor, realize, section_pairs

__all__ = ["TFSpec", "realize", "section_pairs", "gramian_factor", "frequency_response", "default_grid",
           "resonances", "transfer_matrix", "NormResult", "IllPosedInterconnectionError",
           "hinf_norm", "lft_lower", "response_accuracy", "max_real_pole", "is_stable", "ss_data"]
