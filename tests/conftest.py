import os
from pathlib import Path

import matplotlib
import pytest

matplotlib.use("Agg")
os.environ.setdefault("MPLBACKEND", "Agg")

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
