import os
import tempfile
from pathlib import Path

import matplotlib
import pytest

matplotlib.use("Agg")
os.environ.setdefault("MPLBACKEND", "Agg")
# the controller cache of synthesize/simulate (workbench.cli.cache) goes to a folder of this test
# session, never into the user's ~/.cache (subprocesses inherit it)
os.environ.setdefault("WORKBENCH_CACHE_DIR", tempfile.mkdtemp(prefix="workbench-test-cache-"))

ROOT = Path(__file__).resolve().parents[1]
DESIGN = ROOT / "designs" / "zhang2005.toml"


@pytest.fixture(scope="session")
def design_path():
    return DESIGN


@pytest.fixture(scope="session")
def design():
    from workbench.design.model import load

    return load(DESIGN)


@pytest.fixture(scope="session")
def paper_plant(design):
    from workbench.plant import generalized_plant

    return generalized_plant(design)
