"""The flat API and the old module paths of release 0.1 (kept for one release)."""

import importlib
import subprocess
import sys
import warnings

import pytest

import workbench
from workbench.compat import OLD_PATHS

# names that users of 0.1 imported from each old path (README examples and notebooks of 0.1)
OLD_NAMES = {
    "workbench.hinf": ["hinfsyn_lmi", "hinfsyn", "hinfsyn_riccati", "HinfResult"],
    "workbench.mu": ["mu_bounds", "MuResult", "Block", "frequency_response", "dk_iteration", "fit_dscale"],
    "workbench.dk": ["dk_iteration", "DKResult", "fit_dscale"],
    "workbench.norms": ["hinf_norm", "lft_lower", "is_stable"],
    "workbench.interconnect": ["generalized_plant", "NMEAS", "NCON"],
    "workbench.reduce": ["reduce_controller", "discretize_controller"],
    "workbench.margins": ["disk_margin", "loop_margins"],
    "workbench.report": ["atomic_write_json", "statespace_to_dict", "plot_singular_values"],
    "workbench.compleib": ["load_problem"],
    "workbench.examples": ["skogestad_p325"],
}


@pytest.mark.parametrize("old", sorted(OLD_PATHS))
def test_old_path_imports_with_a_deprecation_warning(old):
    sys.modules.pop(old, None)
    with pytest.warns(DeprecationWarning, match="deprecated"):
        mod = importlib.import_module(old)
    for name in OLD_NAMES.get(old, []):
        assert callable(getattr(mod, name)) or getattr(mod, name) is not None, f"{old}.{name}"
    with pytest.raises(AttributeError):
        mod.no_such_name_anywhere


def test_old_path_gives_the_same_objects_as_the_new_one():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        from workbench.hinf import hinfsyn_lmi as old
    assert old is workbench.hinfsyn_lmi


@pytest.mark.parametrize("name", sorted(set(workbench.__all__) - {"__version__"}))
def test_flat_api_names_resolve(name):
    assert getattr(workbench, name) is not None


def test_unknown_flat_name_is_an_attribute_error():
    with pytest.raises(AttributeError, match="no attribute"):
        workbench.hinfsyn_by_magic


def test_import_workbench_is_light():
    """`import workbench` must not pull in the heavy solvers (the flat names resolve lazily)."""
    code = ("import sys, workbench; heavy = [m for m in ('cvxpy', 'casadi', 'dask', 'control') "
            "if m in sys.modules]; print(','.join(heavy))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip()
    assert out == "", f"import workbench imported {out}"
