"""The independent check of a synthesized controller shared by the synthesis tests: the closed loop
recomputed from the plant and the controller (not read from the result), its stability, its H∞
norm against the result's γ and the verification rule, and against COMPleib's reference."""
import pytest

from workbench.lti.norms import hinf_norm, is_stable, lft_lower

__all__ = ["check_against_reference"]


def check_against_reference(P, res, ny, nu, ref, rel):
    """``(γ, F_l(P, K))`` of ``res.K`` recomputed here; asserts the loop stable, γ equal to
    ``res.gamma`` within ``rel``, at most ``res.gamma_lmi (1 + 1e-3)`` (the verification rule,
    VERIFY_NORM_RTOL) and at most 1.01 × ``ref`` (COMPleib's target)."""
    CL = lft_lower(P, res.K, ny, nu)
    assert is_stable(CL)
    g = hinf_norm(CL).value
    assert g == pytest.approx(res.gamma, rel=rel)
    assert g <= res.gamma_lmi * (1 + 1e-3)
    assert g <= 1.01 * ref
    return g, CL
