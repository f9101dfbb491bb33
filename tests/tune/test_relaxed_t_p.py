"""The relaxed model in t_p (workbench.tune.relaxed): Eq. 19's window ends as a Gaussian pulse whose
peak is below 1 off the step grid, and what that does to the "no window yet" value of e_max.

Before the supervisor's running maximum and e_max were held at E_HELD_RATIO x e2 in the traced step,
the initial e_max of 1e3 m ("no window finished yet") was blended into every later window by the
part 1 - peak of the pulse that is not 1 when t_p is not a multiple of the step: 1e-4 relative off
the grid left e_max ~1e-1 m >> e2 for windows, MRAC never engaged, and the relaxed cost of the
scenario below was H-inf alone's (1.0008) at every t_p off the grid and 0.9904 on it: the central
difference of the relaxed cost was exactly 0 while its reverse-mode derivative was -145 (the slope
of the cusp at the grid point)."""

import math
from pathlib import Path

import numpy as np
import pytest

from workbench.sim.engine import run_batch
from workbench.tune.gradcheck import exact_gradient_check
from workbench.tune.polish import point_names

from tests.tune.relaxed_case import relaxed_case

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def case():
    """Draw 3 of job seed 0 on the recommended design (t_p = 0.5 s = 1000 steps; MRAC engages at
    2.5 s in the exact run) and the exact run's e_max."""
    c = relaxed_case(ROOT / "designs" / "zhang2005_recommended.toml", 3, metric_from_s=0.5)
    res = run_batch(c["D"], c["sc"], c["K"], mode="hybrid", bumpless=True, backend="casadi", record=("e_max",))
    m = c["m"]
    row = 0
    for name, n in m.L.sizes.items():
        if name == "e_max":
            break
        row += n
    return dict(c, e_max=np.asarray(res.outputs["e_max"]).ravel(), row=row)


def test_off_the_step_grid_the_first_windows_still_end(case):
    """t_p 1e-4 relative off the grid (its second window end 0.2 steps from a step): the relaxed
    e_max after the second window is a measured identification error, below e1 like the exact
    run's (measured 3.5e-6 m against the exact 6.4e-7 m; before the hold: ~1e-1 m)."""
    m, x = case["m"], case["x"]
    z = m.to_z(x)
    z[2] += 1e-4
    S = np.asarray(m.S(z, m.sharpness(3.0e3)))
    e1 = case["D"].supervisor.e1
    assert case["e_max"][2100] < e1                       # the exact run identified the plant by then
    assert 0.0 < S[case["row"], 2100] < e1


def test_the_relaxed_cost_is_continuous_in_t_p_across_the_grid(case):
    """At 1e-5 relative off the grid the relaxed cost is within 2e-3 of its value on the grid
    (measured -8e-4 and +5e-4; before the hold +0.0104 on both sides, MRAC disabled), and the
    reverse-mode derivative in log t_p is the relaxed cost's own central difference at 1e-7
    (within 1e-3 relative: truncation ~step^2 x the third derivative, rounding 1e-16 / 1e-7 of
    a cost ~1; measured 2e-5)."""
    m, x = case["m"], case["x"]
    k = m.sharpness(3.0e3)
    J0, g = m.value_and_grad(x, 3.0e3)
    z = m.to_z(x)
    for d in (1e-5, -1e-5):
        zz = z.copy()
        zz[2] += d
        assert abs(float(m.J(zz, k)) - J0) < 2e-3, d
    zp, zm = z.copy(), z.copy()
    zp[2] += 1e-7
    zm[2] -= 1e-7
    fd = (float(m.J(zp, k)) - float(m.J(zm, k))) / 2e-7
    assert abs(g[2] - fd) <= 1e-3 * abs(fd), (g[2], fd)


@pytest.mark.slow
def test_the_exact_cost_has_no_derivative_in_t_p_at_the_grid(case):
    """Why the polish holds t_p: each grid step h of t_p moves window j's end by j steps, so the
    exact cost is a staircase at the grid's resolution (measured on this scenario over +-4 steps:
    1.044, 1.100, 1.010, 1.001, 0.999, 0.994, 0.994, 0.995, 0.997); the exact runs one and two
    steps away switch at other steps than at the centre, and the gradient check classes t_p as a
    staircase, while the relaxed derivative (-145 per unit log t_p, the local slope of the
    Gaussian pulses) is no estimate of a trend over grid steps."""
    m, x = case["m"], case["x"]
    h, tp = m.h, x[2]
    steps = (math.log1p(2 * h / tp) * 0.999, math.log1p(h / tp) * 0.999)      # snapped to +-2, +-1 steps
    r = exact_gradient_check(m, x, k=3.0e3, steps=steps, variables=[2], names=point_names(m)[2:3])
    row = r["rows"][0]
    assert row["name"] == "t_p" and not row["same_switching"] and row["class"] == "staircase", row
