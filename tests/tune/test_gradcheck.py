"""The relaxed model's gradient against central differences of the EXACT simulator
(workbench.tune.gradcheck), on the recommended design's supervisor options."""

from pathlib import Path

import numpy as np
import pytest

from workbench.tune.gradcheck import exact_gradient_check, summarize
from workbench.tune.polish import point_names
from workbench.tune.relaxed import RelaxedModel

from tests.tune.relaxed_case import GM, relaxed_case

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def case():
    """One 4-s training scenario of the recommended design (immediate fallback, performance monitor,
    engagement gate; a jump at 1-2 s), the model the job's polish builds (paired cost, Gaussian
    window pulse, G_m and the thresholds as variables), and the exact central differences."""
    # the recommended design as it was before engage_check, abort_margin and the converged-estimate
    # guard (kept verbatim in benchmarks/cases): this check pins the smooth counterparts of the
    # options it has; engage_check's (its recorded ratio against engage_margin) and the others the
    # shipped file turns on are checked on that file in test_relaxed_options.py
    # draw 4: MRAC engaged over 1.0-1.49 s and from 3.0 s (draw 0 no longer engages since the H-inf
    # record the performance monitor compares against is the smaller of its fast and window ratios)
    c = relaxed_case(ROOT / "benchmarks" / "cases" / "zhang2005_recommended_before.toml", 4)
    D, sc, K, w, kw, m, x = (c[k] for k in ("D", "sc", "K", "w", "kw", "m", "x"))
    # the classification by the two differences alone (same_switching=False): what these tests pin is
    # the 30 % rule at steps 0.2 and 0.1; the switching test is in test_relaxed_options.py
    res = exact_gradient_check(m, x, k=1.0e3, names=point_names(m), same_switching=False)
    return dict(D=D, sc=sc, K=K, w=w, kw=kw, m=m, x=x, res=res)


def test_the_exact_cost_is_smooth_in_G_m_and_a_staircase_in_the_switching(case):
    """What the check classifies: G_m moves the RST controller continuously, so the exact cost's
    central differences at steps 0.2 and 0.1 (log units) agree within 30 % on every G_m pole
    parameter; e1, e2, t_p and the thresholds move switches, so none of them is classified
    smooth at these steps (flat: no switch moved; staircase: the two differences disagree)."""
    rows = case["res"]["rows"]
    assert [r["name"] for r in rows][:3] == ["e1", "e2", "t_p"] and rows[-2]["name"] == "perf_margin"
    assert all(r["class"] == "smooth" for r in rows[GM])
    assert all(r["class"] in ("flat", "staircase") for r in rows[:3] + rows[9:])
    assert all(abs(r["exact_half"]) > 1e-3 for r in rows[GM])          # a real slope, not noise


def test_frozen_schedule_gradient_is_the_exact_simulators(case):
    """The model traced with EXACT operations (decisions and the RST schedule frozen at the
    reference run) has casadi's gradient in G_m within a factor 1.5 of the exact simulator's
    central differences at step 0.1 on every G_m parameter, same sign (measured within 15 %):
    the frozen schedule (estimates of the run held where the RST is re-solved) is not what
    separates the relaxed gradient from the exact one."""
    c = case
    me = RelaxedModel(c["D"], c["sc"], c["K"], c["w"], exact=True, **c["kw"])
    r = exact_gradient_check(me, c["x"], agree_factor=1.5, variables=range(3, 9), names=point_names(me)[3:9],
                             differences=c["res"]["differences"][GM], same_switching=False)
    assert r["n_smooth"] == 6 and r["n_agree"] == 6, r["rows"]


def test_relaxed_gradient_sign_agrees_with_the_exact_simulator_in_G_m(case):
    """The relaxed gradient (k = 1e3, the polish's first round) has the sign of the exact central
    differences on at least 5 of the 6 G_m parameters (measured 6 of 6). Its magnitude used to be
    3-15 x smaller (ratios 0.09-0.25): the relaxed loop's 'no window yet' e_max leaked into later
    windows and blended MRAC out. With e_max held at 2 e2 in the traced step the measured ratios are
    0.85-1.00, so where the signs agree the magnitudes now agree within gradcheck's factor 1.5 too
    (the factor of the exact-operation test above)."""
    rows = case["res"]["rows"][GM]
    signs = sum(r["relaxed"] * r["exact_half"] > 0 for r in rows)
    assert signs >= 5, rows
    ratios = np.array([r["relaxed"] / r["exact_half"] for r in rows])
    agree = ratios[ratios > 0]
    assert np.all((agree > 1 / 1.5) & (agree < 1.5)), ratios
    s = summarize(case["res"]["rows"])
    assert s["n"] == 11 and s["n_smooth"] + s["n_flat"] + s["n_staircase"] == 11
