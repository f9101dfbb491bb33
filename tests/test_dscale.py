"""Tests of workbench.analysis.dscale: stable minimum-phase fits of D-scales.

Tolerances: a first-order scale is recovered to 1e-3 in magnitude (the fit's
own tolerance); the realized d(s) and the fit's magnitude formula agree to
1e-9 (the same model, two evaluations).
"""

from __future__ import annotations

import numpy as np
import pytest

from workbench.analysis.dscale import fit_dscale
from workbench.errors import SystemShapeError
from workbench.lti.freq import frequency_response
from workbench.lti.norms import is_stable


def test_fit_dscale_recovers_first_order_scale():
    w = np.logspace(-2, 3, 200)
    d = 3.0 * np.abs((1j * w + 1.0) / (1j * w + 10.0))
    f = fit_dscale(w, d)
    assert f.order == 1 and f.within_tol and f.ok
    assert f.max_log_error < np.log1p(1e-3)
    assert np.all(f.poles < 0) and np.all(f.zeros < 0)
    mag = np.abs(frequency_response(f.tf, w)[:, 0, 0])
    assert np.allclose(mag, d, rtol=1e-3)
    assert np.allclose(f.magnitude(w), mag, rtol=1e-9)      # the model formula is the realized system
    inv = np.abs(frequency_response(f.inverse, w)[:, 0, 0])
    assert np.allclose(inv * mag, 1.0, rtol=1e-9)


def test_fit_dscale_constant_and_bad_input():
    f = fit_dscale(np.logspace(0, 1, 5), np.full(5, 2.0))
    assert f.order == 0 and np.isclose(f.gain, 2.0)
    with pytest.raises(SystemShapeError, match="equal-length"):
        fit_dscale([1, 2], [1.0])
    with pytest.raises(SystemShapeError, match="weights"):
        fit_dscale([1, 2], [1.0, 2.0], weights=[1.0])
    with pytest.raises(SystemShapeError, match="tol"):
        fit_dscale([1, 2], [1.0, 2.0], tol=0.0)


def test_fit_dscale_roots_stay_in_the_data_range():
    """Data that ask for a root far outside the grid (here a slope that never
    ends) get roots clamped to one decade beyond it: no 1e14 rad/s poles."""
    w = np.logspace(-1, 2, 60)
    d = w ** 1.5
    f = fit_dscale(w, d, order=3, root_range=10.0)
    roots = np.abs(np.r_[f.zeros, f.poles])
    assert roots.min() >= 1e-2 * (1 - 1e-9) and roots.max() <= 1e3 * (1 + 1e-9)
    assert is_stable(f.tf) and is_stable(f.inverse)
