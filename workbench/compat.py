"""Old module paths of workbench 0.1 (before the layered layout), kept for one release.

``import workbench.hinf`` (and the other paths of :data:`OLD_PATHS`) still works: the import
finds the module of the new layout that holds those names, warns once with a
:class:`DeprecationWarning` that names the new path, and registers it under the old name.
Nothing in the package itself uses these paths; they exist for users' notebooks and scripts.
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.util
import sys
import warnings

# old path -> the module(s) of the new layout that export the same public names (searched in order)
OLD_PATHS = {
    "workbench.schema": "workbench.design.schema",
    "workbench.scenario_spec": "workbench.design.scenarios",
    "workbench.tune.spec": "workbench.design.tuning",
    "workbench.tune.reference_model": "workbench.design.reference_model",
    "workbench.norms": "workbench.lti.norms",
    "workbench.interconnect": "workbench.plant",
    "workbench.hinf": "workbench.synthesis",
    "workbench.dgkf": "workbench.synthesis.dgkf",
    "workbench.lmi_reduction": "workbench.synthesis.lmi_reduced",
    "workbench.reduce": "workbench.synthesis.implement",
    "workbench.mu": "workbench.analysis",
    "workbench.dk": "workbench.analysis",
    "workbench.margins": "workbench.analysis.margins",
    "workbench.report": ("workbench.artefacts", "workbench.analysis.plots"),
    "workbench.scenarios": "workbench.tune.scenarios",
    "workbench.compleib": "workbench.problems.compleib",
    "workbench.examples": "workbench.problems.examples",
}


class _OldPathLoader(importlib.abc.Loader):
    def __init__(self, new):
        self.new = (new,) if isinstance(new, str) else tuple(new)

    def create_module(self, spec):
        return None  # the default module object; exec_module makes it forward to the new one

    def exec_module(self, module):
        new = " / ".join(self.new)
        warnings.warn(f"{module.__name__} is deprecated and will be removed in the next release; "
                      f"import {new} (or the flat names of workbench) instead",
                      DeprecationWarning, stacklevel=2)
        targets = [importlib.import_module(m) for m in self.new]

        # PEP 562: attribute look-ups on the old module are answered by the new one(s), so the
        # new modules' own identity (__name__, __spec__) is left untouched
        def forward(name):
            for t in targets:
                if hasattr(t, name):
                    return getattr(t, name)
            raise AttributeError(f"{module.__name__} (deprecated alias of {new}) has no attribute {name!r}")

        module.__getattr__ = forward
        module.__dir__ = lambda: sorted({n for t in targets for n in dir(t)})
        module.__doc__ = f"Deprecated alias of {new}."


class OldPathFinder(importlib.abc.MetaPathFinder):
    """Resolves the names of :data:`OLD_PATHS` to their new modules."""

    def find_spec(self, fullname, path=None, target=None):
        new = OLD_PATHS.get(fullname)
        if new is None:
            return None
        return importlib.util.spec_from_loader(fullname, _OldPathLoader(new))


def install() -> None:
    """Put the finder on :data:`sys.meta_path` once (called by ``workbench/__init__.py``)."""
    if not any(isinstance(f, OldPathFinder) for f in sys.meta_path):
        sys.meta_path.insert(0, OldPathFinder())
