"""``[supervisor]``: the hybrid supervisor of Sec. 6.1 (Eq. 19, Fig. 10) and its options that are
not in the paper (all off unless set; see :mod:`workbench.sim.supervisor`)."""

from __future__ import annotations

from dataclasses import dataclass

from workbench.design.schema import join, number, table
from workbench.errors import DesignError

__all__ = ["SupervisorSpec", "parse_supervisor", "flag"]


def flag(raw, path) -> bool:
    """A TOML boolean, or a :class:`DesignError` at ``path``."""
    if not isinstance(raw, bool):
        raise DesignError(path, f"expected true or false, got {type(raw).__name__} {raw!r}")
    return raw


@dataclass(frozen=True)
class SupervisorSpec:
    """Hybrid supervisor, Sec. 6.1 (Eq. 19, Fig. 10)."""

    t_p: float
    e1: float
    e2: float
    error_filter_hz: float = 100.0
    # not in the paper: fall back as soon as the window's running max of |e_f| exceeds e2
    immediate_fallback: bool = False
    # not in the paper: performance monitor: MRAC's x''/z'' mean-square ratio above perf_margin
    # x H-inf's last one (after perf_settle_s) -> fall back, MRAC locked out until a detected jump
    performance_monitor: bool = False
    perf_margin: float = 1.1
    perf_time_s: float = 0.25
    perf_settle_s: float = 0.25
    # not in the paper: MRAC only with an RST stabilizing every c theta_hat inside the plant
    # box ([mrac] theta_box or the [tuning] ranges), else sigma = 0 (workbench/sim/mrac.py rst_robust)
    robust_check: bool = False
    # not in the paper, need performance_monitor: guard against a degrading H-inf, engagement gate (sim/supervisor.py)
    hinf_guard: bool = False
    guard_ratio: float = 1.0
    guard_settle_s: float = 0.5
    engage_gate: bool = False
    engage_margin: float = 0.9
    # not in the paper, need engage_gate or hinf_guard: the RST and H-inf predicted on the estimate's
    # segment c theta_hat, |c - 1| <= engage_spread, for the measured spectrum (sim/engage.py)
    engage_check: bool = False
    engage_spread: float = 0.2
    # the guard's "converged": the estimate moved less than this (relative) over a window
    guard_converged: float = 0.02
    # not in the paper, needs engage_gate or hinf_guard: end an engagement whose slow (2 s) x''/z'' ratio
    # exceeds abort_margin x H-inf's held at the engagement (0: off)
    abort_margin: float = 0.0
    # not in the paper, needs engage_check and abort_margin: under MRAC, H-inf's held record is scaled
    # by how much H-inf's predicted isolation (sim/engage.py, on the current estimate and spectrum)
    # moved since the engagement, and MRAC's slow ratio since the engagement is set against it
    abort_predicted: bool = False
    # not in the paper, needs hinf_guard: H-inf's degradation (the guard's test) resets the covariance
    # like a detected plant jump; it lifts no lockout (sim/supervisor.py degradation_onset)
    guard_reset: bool = False
    # not in the paper, needs engage_gate: the gate's engagement needs the guard's converged estimate
    # (moved less than guard_converged over the last window and the running one, no saturation)
    engage_converged: bool = False
    # not in the paper, needs engage_gate or hinf_guard: the lockout after a failed or aborted engagement is
    # lifted once the estimate moved more than this (relative) from the one it was set with and settled (0: off)
    relock_move: float = 0.0
    # not in the paper, needs abort_margin: within 2 s of a detected jump the abort's record of H-inf is its
    # plain ratio since the jump instead of its slow one (which still averages the plant before the jump)
    abort_since_jump: bool = False
    # not in the paper, needs hinf_guard: a saturating H-inf does not refuse the guard's estimate by itself;
    # it must be settled and made on this much unsaturated data since H-inf began degrading (0: off)
    guard_data_s: float = 0.0
    # not in the paper, needs engage_check: an engagement (gate or guard) is refused where the RST's
    # predicted RMS of x_r on the estimate's segment, for the measured spectrum and level of z'', exceeds
    # this fraction of the stroke limit (sim/engage.py; 0: off)
    engage_stroke: float = 0.0
    # not in the paper, needs hinf_guard: the guard's settle time graded by the measured degradation,
    # guard_settle_s x guard_ratio^2 / rho_H and at least a fifth of it (sim/supervisor.py guard_step)
    guard_graded: bool = False
    # not in the paper, needs hinf_guard: during a guard engagement the MRAC tracks G_m with these zeros
    # (rad/s, real, negative, as many as G_m has; its poles and DC gain kept) instead of its own: the
    # reference x_ref passes through B_m'(s) B_m(0) / (B_m(s) B_m'(0)), faded in at the conditioning's
    # lambda (sim/step.py; (): off)
    guard_zeros: tuple = ()
    # not in the paper, needs hinf_guard and relock_move: the guard's lock after a guard engagement ended is
    # lifted like the monitor's lockout, once the estimate moved relock_move from the one it was set with
    guard_relock: bool = False


def parse_supervisor(raw, path):
    """``[supervisor]`` as a :class:`SupervisorSpec` (key paths in errors)."""
    t = table(raw, path, required=("t_p", "e1", "e2"),
              optional=("error_filter_hz", "immediate_fallback", "performance_monitor", "perf_margin",
                        "perf_time_s", "perf_settle_s", "robust_check", "hinf_guard", "guard_ratio",
                        "guard_settle_s", "engage_gate", "engage_margin", "engage_check", "engage_spread",
                        "guard_converged", "abort_margin", "abort_predicted", "guard_reset",
                        "engage_converged", "relock_move", "abort_since_jump", "guard_data_s", "engage_stroke",
                        "guard_graded", "guard_zeros", "guard_relock"))
    e1 = number(t["e1"], join(path, "e1"), positive=True)
    e2 = number(t["e2"], join(path, "e2"), positive=True)
    if not e1 < e2:
        raise DesignError(join(path, "e2"), f"hysteresis needs e1 < e2 (Fig. 10); got e1 = {e1}, e2 = {e2}")
    return SupervisorSpec(t_p=number(t["t_p"], join(path, "t_p"), positive=True), e1=e1, e2=e2,
                          error_filter_hz=number(t.get("error_filter_hz", 100.0), join(path, "error_filter_hz"), positive=True),
                          immediate_fallback=flag(t.get("immediate_fallback", False), join(path, "immediate_fallback")),
                          performance_monitor=flag(t.get("performance_monitor", False),
                                                    join(path, "performance_monitor")),
                          perf_margin=number(t.get("perf_margin", 1.1), join(path, "perf_margin"), positive=True),
                          perf_time_s=number(t.get("perf_time_s", 0.25), join(path, "perf_time_s"), positive=True),
                          perf_settle_s=number(t.get("perf_settle_s", 0.25), join(path, "perf_settle_s"), nonneg=True),
                          robust_check=flag(t.get("robust_check", False), join(path, "robust_check")),
                          **_guard_options(t, path))


def _guard_zeros(raw, path) -> tuple:
    """``guard_zeros``: a list of real, negative zeros (rad/s), as a tuple of floats."""
    if not isinstance(raw, (list, tuple)):
        raise DesignError(path, f"expected a list of negative real zeros (rad/s), got {type(raw).__name__} {raw!r}")
    out = tuple(number(z, f"{path}[{i}]") for i, z in enumerate(raw))
    for i, z in enumerate(out):
        if not z < 0:
            raise DesignError(f"{path}[{i}]", f"expected a negative real zero (rad/s; a stable prefilter pole), got {z}")
    return out


def _guard_options(t, path):
    g = {k: flag(t.get(k, False), join(path, k)) for k in ("hinf_guard", "engage_gate", "engage_check", "abort_predicted",
                                                           "guard_reset", "engage_converged", "abort_since_jump",
                                                           "guard_graded", "guard_relock")}
    for k in [k for k in ("hinf_guard", "engage_gate") if g[k] and not t.get("performance_monitor", False)]:
        raise DesignError(join(path, k), "needs performance_monitor = true (it reads its mean squares)")
    if g["engage_check"] and not (g["hinf_guard"] or g["engage_gate"]):
        raise DesignError(join(path, "engage_check"), "needs engage_gate = true or hinf_guard = true (it is a test of their engagements)")
    spread = number(t.get("engage_spread", 0.2), join(path, "engage_spread"), nonneg=True, hi=0.9)
    conv = number(t.get("guard_converged", 0.02), join(path, "guard_converged"), positive=True)
    abort = number(t.get("abort_margin", 0.0), join(path, "abort_margin"), nonneg=True)
    if abort and not (g["hinf_guard"] or g["engage_gate"]):
        raise DesignError(join(path, "abort_margin"), "needs engage_gate = true or hinf_guard = true (it reads their slow mean squares)")
    if g["guard_reset"] and not g["hinf_guard"]:
        raise DesignError(join(path, "guard_reset"), "needs hinf_guard = true (it acts on the guard's degradation test)")
    if g["engage_converged"] and not g["engage_gate"]:
        raise DesignError(join(path, "engage_converged"), "needs engage_gate = true (it is a test of the gate's engagements)")
    relock = number(t.get("relock_move", 0.0), join(path, "relock_move"), nonneg=True)
    if relock and not (g["hinf_guard"] or g["engage_gate"]):
        raise DesignError(join(path, "relock_move"), "needs engage_gate = true or hinf_guard = true (it reads the guard's convergence test)")
    g["relock_move"] = relock
    if g["abort_since_jump"] and not abort:
        raise DesignError(join(path, "abort_since_jump"), "needs abort_margin > 0 (it corrects the abort's record)")
    data = number(t.get("guard_data_s", 0.0), join(path, "guard_data_s"), nonneg=True)
    if data and not g["hinf_guard"]:
        raise DesignError(join(path, "guard_data_s"), "needs hinf_guard = true (it is a test of the guard's engagements)")
    g["guard_data_s"] = data
    stroke = number(t.get("engage_stroke", 0.0), join(path, "engage_stroke"), nonneg=True, hi=1.0)
    if stroke and not g["engage_check"]:
        raise DesignError(join(path, "engage_stroke"), "needs engage_check = true (it is a test of its predictor)")
    g["engage_stroke"] = stroke
    if g["guard_graded"] and not g["hinf_guard"]:
        raise DesignError(join(path, "guard_graded"), "needs hinf_guard = true (it grades the guard's settle time)")
    if g["guard_relock"] and not (g["hinf_guard"] and relock):
        raise DesignError(join(path, "guard_relock"), "needs hinf_guard = true and relock_move > 0 (the move that lifts it)")
    g["guard_zeros"] = _guard_zeros(t.get("guard_zeros", []), join(path, "guard_zeros"))
    if g["guard_zeros"] and not g["hinf_guard"]:
        raise DesignError(join(path, "guard_zeros"), "needs hinf_guard = true (it acts during the guard's engagements)")
    if g["abort_predicted"] and not (g["engage_check"] and abort):
        raise DesignError(join(path, "abort_predicted"),
                          "needs engage_check = true (its predictor) and abort_margin > 0 (the margin it applies)")
    return dict(g, engage_spread=spread, guard_converged=conv, abort_margin=abort, **{k: number(t.get(k, v), join(path, k), positive=k != "guard_settle_s", nonneg=True)
                      for k, v in (("guard_ratio", 1.0), ("guard_settle_s", 0.5), ("engage_margin", 0.9))})
