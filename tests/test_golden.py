"""Golden outputs of the documented entry points, recorded before the issue-12 restructure.

The restructure moves code without changing what it computes, so every number must come out
identical (rtol 0): the same operations run in the same order on the same machine kind. A
change that alters a number on purpose re-records the golden files with
``python tests/golden/capture.py`` and says in its commit message which numbers moved and by
how much.
"""

import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from tests.golden.capture import HERE, compute  # noqa: E402
from tests.golden.compare import compare_all  # noqa: E402


@pytest.fixture(scope="module")
def recomputed(tmp_path_factory):
    return compute(tmp_path_factory.mktemp("golden"))


@pytest.mark.parametrize("name", ["report", "controller", "fig14", "jump", "tune"])
def test_golden_output_unchanged(recomputed, name):
    d = compare_all({name: recomputed[name]}, HERE)[name]
    assert not d, f"{len(d)} values differ from tests/golden/{name}.json, first: {d[:5]}"
