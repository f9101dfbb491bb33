"""No public function of the package takes more than MAX_PARAMETERS parameters.

A function with a long argument list is grouped into a small frozen options object
(``HinfOptions``, ``MuOptions``, ``DKOptions``, ``JobOptions``: ``f(..., options=None, **kw)``,
the keywords overriding the object's fields). Read from the source (AST), so no module is
imported: public module-level functions and public methods of public classes, ``self`` / ``cls``
not counted, ``*args`` / ``**kw`` counted as one each. Nested functions are not API.
"""

import ast
import functools
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[2] / "workbench"
MAX_PARAMETERS = 10

#: functions that keep a longer list, each with why (module path relative to the package: name)
ALLOWED = {
    # the batch's three inputs and its run options, every option keyword-only with a default
    "sim/engine.py:run_batch": "design, scenarios, K and eight keyword options (mode .. signals)",
    # internal steps of the synthesis routes: each argument is a distinct array or level of one
    # LMI problem, called from one place
    "synthesis/result.py:build_result": "the fields of the HinfResult it builds and verifies",
    "synthesis/dgkf.py:riccati_bracket": "the partitioned plant's blocks and the bisection's levels",
    "synthesis/lmi_sgc.py:stage2": "one fixed-level SDP: plant, levels, stage-1 solution, solver",
    "synthesis/lmi_projected.py:stage2": "one fixed-level SDP: plant, levels, stage-1 solution, solver",
    "synthesis/discrete.py:hinfsyn_discrete": "the direct discrete route's plant, rate and options",
    "synthesis/central.py:central_result": "the plant, its preconditioned form, chain and bisection, then keyword-only "
                                           "gates and timing (called by central_attempt and the regularized route)",
    "analysis/dscale.py:fit_dscale": "the fit's data, weights, order and its search limits",
    "sim/supervisor.py:guard_step": "one step of the supervisor's guard: its state and inputs",
    "linsim/montecarlo.py:entries": "the worker task's draws and the loop it runs them on",
    "tune/optimize.py:propose_candidates": "the optimiser protocol's arguments (run_job's propose=)",
    "tune/optimize.py:solve_relaxed": "one IPOPT solve: model, start, bounds, sharpness, solver",
    "tune/polish.py:polish": "the job's design, spec, controller, scenarios, references and start, then keyword-only IPOPT knobs",
    "tune/gradcheck.py:exact_gradient_check": "model and point, then the check's keyword-only steps and tolerances",
}


def _count(fn: ast.FunctionDef, method: bool) -> int:
    a = fn.args
    names = [x.arg for x in a.posonlyargs + a.args]
    n = len(names) + len(a.kwonlyargs) + bool(a.vararg) + bool(a.kwarg)
    return n - 1 if method and names and names[0] in ("self", "cls") else n


@functools.lru_cache(maxsize=1)
def public_signatures() -> tuple:
    """``("path:Name", parameter count)`` of every public function and method."""
    return tuple(_signatures())


def _signatures():
    for path in sorted(PACKAGE.rglob("*.py")):
        rel = path.relative_to(PACKAGE).as_posix()
        if any(part.startswith("_") and part != "__init__.py" for part in rel.split("/")):
            continue
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for node in tree.body:
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and not node.name.startswith("_"):
                yield f"{rel}:{node.name}", _count(node, False)
            elif isinstance(node, ast.ClassDef) and not node.name.startswith("_"):
                for m in node.body:
                    if isinstance(m, (ast.FunctionDef, ast.AsyncFunctionDef)) and not m.name.startswith("_"):
                        yield f"{rel}:{node.name}.{m.name}", _count(m, True)


def test_no_public_function_has_a_long_argument_list():
    long = {name: n for name, n in public_signatures() if n > MAX_PARAMETERS and name not in ALLOWED}
    assert not long, (f"public functions with more than {MAX_PARAMETERS} parameters (group them into a "
                      f"frozen options object, or allow-list one with the reason): {long}")


def test_the_allow_list_names_only_long_functions_that_exist():
    counts = dict(public_signatures())
    stale = {name for name in ALLOWED if counts.get(name, 0) <= MAX_PARAMETERS}
    assert not stale, f"allow-listed but gone or short now (remove them from ALLOWED): {sorted(stale)}"


@pytest.mark.parametrize("name", ["analysis/mu.py:mu_bounds", "analysis/dk.py:dk_iteration",
                                  "tune/job.py:run_job", "synthesis/strategy.py:hinfsyn_lmi"])
def test_the_option_objects_replace_the_long_lists(name):
    assert dict(public_signatures())[name] <= 6
