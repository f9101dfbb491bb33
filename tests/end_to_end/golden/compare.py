"""Comparison of recomputed outputs with the golden files (used by test_golden.py and capture.py).

Each recorded number belongs to a quantity class with a tolerance stated by what determines the
number, not by how much it happened to move between two machines (:data:`REPORT_RULES`,
:data:`SIM_RULES`, :data:`TUNE_RULES`; the first pattern that matches a key path, or one of its
prefixes, decides). Numbers that no record can pin down - a design downstream of an SDP whose
solution set is not a point, a tuning run's selection - are checked for what is guaranteed
(:func:`report_guarantees`, :func:`controller_invariants`, :func:`sim_behaviour`,
:func:`tune_behaviour`) and are not recorded. A key without a rule is a failure: a new output
gets a class on purpose.

Rule kinds: ``("exact",)`` equality (statuses, counts, choices, times quantized to the step);
``("rel", r)`` relative tolerance r; ``("factor", f)`` within a factor f (a diagnostic read as an
order of magnitude); ``("text",)`` a string, not compared (free text that formats the
numbers compared under their own keys); ``("unrecorded",)`` not compared with a record (checked
by a behaviour function instead, or a duration of computation).
"""

from __future__ import annotations

import fnmatch
import json
import math
from pathlib import Path

EXACT, TEXT, UNRECORDED = ("exact",), ("text",), ("unrecorded",)


def rel(r):
    return ("rel", float(r))


# --- tolerances of the quantity classes (each with what determines the number) -----------------
#: The Riccati gamma bisection visits the same levels in the same order (log midpoints of the same
#: bracket); each verdict is an eigenvalue test whose margin is far above round-off, so its ends
#: are the same floating-point numbers up to the ulps of the midpoint arithmetic. A kernel that
#: flipped a verdict would move an end by a whole bracket width (1e-4 relative): a real change.
BISECTION_RTOL = 1e-12
#: A number computed from the paper's continuous controller, then evaluated by the
#: verification tools (the H-inf norm is certified to (1 + 2e-7) by its Hamiltonian test,
#: lti.norms.hinf_norm rtol 1e-7; mu, margins and poles are deterministic searches and
#: eigenvalue problems on that controller). The controller is NOT determined by the
#: mathematical problem to this tolerance: where Clarabel stops on the fixed-level SDP moves
#: with round-off (data x (1 + 1e-16 N(0,1)) moves the verified gamma by 7e-6, another linear
#: solver by 2.5e-5, other settings by up to 1.3e-4; benchmarks/repro_sdp_round_off.py,
#: results/sdp_round_off.md), and every one of those controllers verifies. So 1e-6 pins one
#: floating-point program (cvxpy's assembly, Clarabel with faer, its settings), which between
#: two CPU kinds moved these numbers by <= 9e-12; a change of that program or its versions is
#: expected to move the record by up to ~1e-4 and is re-recorded with the reason stated, while
#: the behaviour checks and the verification (recomputed closed-loop norm and poles) hold the
#: meaning.
CONTROLLER_RTOL = 1e-6
#: The location of a smooth maximum (peak frequencies of mu, of the nominal performance, of the
#: robust stability margin): a change eps in the function moves its argmax by O(sqrt(eps)),
#: so sqrt(CONTROLLER_RTOL).
PEAK_FREQUENCY_RTOL = 1e-3
#: Plant-only numbers (preconditioning scalings, omega0): deterministic linear algebra on the
#: design's data (balancing SVDs, Gramians); round-off enters at 1e-16 times the conditioning
#: of those problems (the state transform's condition number is 6e8), hence 1e-6.
PLANT_RTOL = 1e-6
#: The stage-1 optimum of the discrete (delta-form) SDP: the infimum of a problem whose optimal
#: set is not a point, where the interior point stops short of the boundary. A record can pin it
#: only relative to the back-off the design takes above it (backoff - 1 = 1 %): a tenth of it.
DISCRETE_OPT_RTOL = 1e-3
#: Closed-loop gammas of the discrete design (design model, sampled-data check, reduced): any
#: controller of the SDP's solution set at the level is admissible, and its norm lies anywhere in
#: [gamma_opt, backoff * gamma_opt], an interval of relative width backoff - 1 = 1e-2.
DISCRETE_GAMMA_RTOL = 1e-2
#: The simulator with a fixed (golden) controller: the same floating-point program on the same
#: data, whose only variation across CPUs is the BLAS kernel's summation order in the few
#: matrix products and solves of the RST re-solve, propagated through a stable loop: 1e-9
#: relative (a change of the re-solve's operation order is held to the same 1e-9).
SIM_RTOL = 1e-9
#: The tuning job's costs of the loops that do not depend on the selection (H-inf alone, MRAC
#: alone, the paper's values) on the job's seeded scenarios with the golden controller: means of
#: simulator outputs (SIM_RTOL) over 2-4 runs, with the paired ratio dividing two of them; 1e-6.
TUNE_COST_RTOL = 1e-6
#: Condition numbers of solver solutions (cond(I - XY), the fast pole of the near-optimal
#: Riccati controller at 1e8 rad/s, set by 1 / (1 - rho(XY) / gamma^2)): diagnostics whose
#: relative sensitivity is the condition number itself; read as orders of magnitude.
DIAGNOSTIC_FACTOR = 10.0

REPORT_RULES = [
    # durations of computation, paths, hashes of files
    ("analysis_time_s", UNRECORDED), ("solve_time_s", UNRECORDED), ("discrete_solve_time_s", UNRECORDED),
    ("solver_stats.stage_times_s", UNRECORDED), ("timings_s", UNRECORDED),
    ("validation.worst_case_delta.wall_s", UNRECORDED), ("artefacts", UNRECORDED), ("design_file", UNRECORDED),
    ("solver_stats.iterations", UNRECORDED),      # the interior point's count: kernel round-off may add one
    # what the run's numbers depend on besides the design: this environment's, not the record's
    ("solver_route.source_hash", UNRECORDED), ("solver_route.solver_versions.*", UNRECORDED),
    # free text: the numbers it formats are compared under their own keys
    ("*reason", TEXT), ("*note", TEXT),
    # the Riccati bracket
    ("gamma_opt", rel(BISECTION_RTOL)), ("gamma_solver_min", rel(BISECTION_RTOL)),
    ("gamma_lower", rel(BISECTION_RTOL)), ("*riccati_start", rel(BISECTION_RTOL)),
    ("solver_stats.attempts.*.gamma_opt", rel(BISECTION_RTOL)),
    # the continuous fixed-level LMI controller and everything computed from it
    ("gamma_lmi", rel(BISECTION_RTOL)),          # = backoff * gamma_opt
    ("solver_stats.cond_I_minus_XY", ("factor", DIAGNOSTIC_FACTOR)),
    ("riccati_controller_fastest_pole_rad_s", ("factor", DIAGNOSTIC_FACTOR)),
    ("solver_stats.explicit_lmi_max_eig", UNRECORDED),    # a certificate: < 0 (report_guarantees)
    # a rounding-error estimate (Hessenberg vs refined evaluation of the loop, ~1e-7 on the paper's):
    # it moves with the BLAS kernel; what it decides, the level's 'accepted', is compared exactly
    ("solver_stats.attempts.*.central_levels.*.evaluation_agreement", UNRECORDED),
    ("*omega_rad_s", rel(PEAK_FREQUENCY_RTOL)), ("mu_peak_frequency_rad_s", rel(PEAK_FREQUENCY_RTOL)),
    ("*disk_frequency_rad_s", rel(PEAK_FREQUENCY_RTOL)),      # where the disk margin is smallest
    ("validation.worst_case_delta.omega0_rad_s", rel(PEAK_FREQUENCY_RTOL)),
    ("preconditioning.realization", EXACT), ("preconditioning.gamma_normalization", EXACT),
    ("preconditioning.*", rel(PLANT_RTOL)),
    # the direct discrete design (report_guarantees checks its bounds)
    ("gamma_discrete_opt", rel(DISCRETE_OPT_RTOL)), ("gamma_discrete_lmi", rel(DISCRETE_OPT_RTOL)),
    ("gamma_discrete", rel(DISCRETE_GAMMA_RTOL)), ("gamma_discrete_design", rel(DISCRETE_GAMMA_RTOL)),
    ("gamma_discrete_full", rel(DISCRETE_GAMMA_RTOL)),
    ("discrete_order", UNRECORDED),               # an order search on that design: within its limits
    # simulations with the freshly synthesized discrete controller: behaviour, not values
    ("validation.fig14.switch_times_s", EXACT), ("validation.jump.switch_times_s", EXACT),
    ("validation.*.saturation_time*", EXACT), ("validation.*.status", EXACT),
    ("validation.fig14.*", UNRECORDED), ("validation.jump.*", UNRECORDED),
    ("validation.truth_monte_carlo.*.max_envelope_growth", UNRECORDED),
    ("validation.truth_monte_carlo.*.rms_ratio_median", UNRECORDED),
    ("validation.worst_case_delta.envelope_growth_second_half", UNRECORDED),
    ("validation.worst_case_delta.growth_rate_per_s", UNRECORDED),
    ("validation.worst_case_delta.growth_rel_error", UNRECORDED),
    # the worst-case Delta and its LFT pole come from mu of the continuous controller
    ("validation.worst_case_delta.*", None),      # None: by value type (below)
    ("validation.truth_monte_carlo.*", None),
    ("*", None),
]
# None: strings, bools, None and integers exact; other numbers functions of the continuous
# controller (gamma, gamma_reduced, gamma_discretized*, mu, margins, poles): CONTROLLER_RTOL
DEFAULT_NUMBER = rel(CONTROLLER_RTOL)

SIM_RULES = [
    ("wall_seconds", UNRECORDED), ("controller_source", UNRECORDED),
    # the supervisor decides at window ends k t_p and counts saturated steps: quantized to the
    # step, so a change is a flipped decision, compared exactly
    ("switch_times_s", EXACT), ("saturation_time_s", EXACT), ("saturation_time_hinf_s", EXACT),
    ("sim_seconds", EXACT), ("rms_window_s", EXACT), ("events", EXACT),
    ("*", None),
]
SIM_NUMBER = rel(SIM_RTOL)

#: the tuning report: what does not depend on the selection is recorded (the loops H-inf alone,
#: MRAC alone and the paper's values on the held-out scenarios, the paper's training and
#: selection costs, the job's sizes and the objective's definition); the tuned loop, the
#: finalists, the refine rounds and every ratio against the tuned loop are behaviour
TUNE_RULES = [
    ("artefacts", UNRECORDED), ("design_file", UNRECORDED), ("elapsed_s", UNRECORDED), ("cpu_parent_s", UNRECORDED),
    ("verdict", TEXT), ("*definition", TEXT), ("optimizer", TEXT), ("selection", TEXT),
    ("tuned", UNRECORDED), ("tuned_*", UNRECORDED), ("finalists", UNRECORDED), ("refine", UNRECORDED),
    ("best_unconstrained_train", UNRECORDED), ("candidates", UNRECORDED), ("improvement", UNRECORDED),
    ("held_out_paired", UNRECORDED), ("tasks_*", UNRECORDED), ("target", UNRECORDED), ("paper_training_rank", UNRECORDED),
    ("isolation_vs_hinf*.tuned", UNRECORDED), ("worst_case*", UNRECORDED),
    # MRAC alone (no H-inf fallback) amplifies the base motion ~14-fold on these scenarios; its
    # adaptive loop carries round-off forward: its RMS ratio moved 1 % between two CPUs with the
    # same code, inputs and controller while its stroke agreed to 1e-13. Behaviour only
    # (tune_behaviour: it isolates worse than H-inf alone, none failed, stroke inside the limit)
    ("mrac_alone.isolation_vs_hinf*", UNRECORDED), ("isolation_vs_hinf*.mrac_alone", UNRECORDED),
    ("rejected", UNRECORDED), ("robustness.points", EXACT), ("robustness.*", None),
    ("paper.reference_model", None),
    ("*", None),
]
TUNE_NUMBER = rel(TUNE_COST_RTOL)


def rule_for(path: str, rules):
    """The first rule whose pattern matches ``path`` or one of its prefixes."""
    parts = path.split(".")
    prefixes = [".".join(parts[:i]) for i in range(len(parts), 0, -1)]
    for pat, rule in rules:
        if any(fnmatch.fnmatchcase(p, pat) for p in prefixes):
            return rule
    return None


def _leaves(x, path=""):
    """(dotted path, value) of every leaf; list items as ``.0``, ``.1``; empty containers are leaves."""
    if isinstance(x, dict) and x:
        for k, v in x.items():
            yield from _leaves(v, f"{path}.{k}" if path else str(k))
    elif isinstance(x, list) and x:
        for i, v in enumerate(x):
            yield from _leaves(v, f"{path}.{i}" if path else str(i))
    else:
        yield path, x


def _resolve(rule, value, number_rule):
    if rule is not None:
        return rule
    if isinstance(value, (bool, str, int)) or value is None:
        return EXACT
    return number_rule


def _agrees(rule, a, b):
    kind = rule[0]
    if kind == "exact":
        return a == b or (isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b))
    if kind == "text":
        return isinstance(b, str)
    if not (isinstance(a, (int, float)) and isinstance(b, (int, float))):
        return a == b
    if math.isnan(a) or math.isnan(b) or math.isinf(a) or math.isinf(b):
        return a == b or (math.isnan(a) and math.isnan(b))
    if kind == "rel":
        return abs(a - b) <= rule[1] * max(abs(a), abs(b))
    if kind == "factor":
        return a == b or (a * b > 0 and abs(math.log(abs(a) / abs(b))) <= math.log(rule[1]))
    raise ValueError(f"unknown rule {rule!r}")


def recorded(data, rules, number_rule):
    """The part of ``data`` a record keeps: every leaf whose rule compares it with a record."""
    out = {}
    for path, v in _leaves(data):
        r = _resolve(rule_for(path, rules), v, number_rule)
        if r is not UNRECORDED:
            out[path] = v
    return out


def compare(record: dict, data, rules, number_rule, name: str) -> list:
    """``(path, recorded, new, rule)`` of every recorded leaf the new output does not reproduce
    within its rule; a leaf of either side that the other lacks is a difference too."""
    new = recorded(data, rules, number_rule)
    out = []
    for path in sorted(set(record) | set(new)):
        if path not in new or path not in record:
            out.append((f"{name}.{path}", record.get(path, "<missing>"), new.get(path, "<missing>"), "presence"))
            continue
        r = _resolve(rule_for(path, rules), record[path], number_rule)
        if not _agrees(r, record[path], new[path]):
            out.append((f"{name}.{path}", record[path], new[path], r))
    return out


RULES = {"report": (REPORT_RULES, DEFAULT_NUMBER), "fig14": (SIM_RULES, SIM_NUMBER),
         "jump": (SIM_RULES, SIM_NUMBER), "tune": (TUNE_RULES, TUNE_NUMBER)}


def compare_all(res: dict, here: Path) -> dict:
    """Every output of ``res`` that has rules, against ``here/NAME.json``."""
    return {name: compare(json.loads((here / f"{name}.json").read_text()), res[name], *RULES[name], name)
            for name in RULES if name in res}
