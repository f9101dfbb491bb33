"""The engagement test of ``[supervisor] engage_check`` (workbench/sim/engage.py): stability on the
estimate's segment against the exact closed-loop poles, the two loops' predicted responses against
python-control, and the spectrum-weighted ratio of a sine against the response at its frequency."""

import control
import numpy as np
import pytest

from workbench.artefacts import statespace_from_dict
from workbench.design.model import load, loads, read_text
from workbench.design.scenarios import DisturbanceSpec, parse_scenario
from workbench.design.tuning import tuning_spec
from workbench.errors import DesignError
from workbench.sim import Scenario, simulate_batch
from workbench.sim.engage import UNSTABLE_M2, EngagePredictor
from workbench.sim.montecarlo import run_specs
from workbench.sim.reference import reference_tf
from workbench.sim.rst import rst_solve
from workbench.tune import scenarios as scenario_generator
from workbench.tune.controller import controller_dict

H = 5e-4


@pytest.fixture(scope="module")
def setup():
    d = load("designs/zhang2005_tuned.toml")
    K = statespace_from_dict(controller_dict(load("designs/zhang2005.toml")))
    return d, K, EngagePredictor(d, K, H, reference_tf(d, "eq2"), 0.2, 0.9)


def _poles_max_real(d, theta, R, S):
    """Largest real part of the roots of A_big R + B_big S, built here from the paper's plant
    b / (s (s^2 + a1 s + a2)) and G_f = 300 / (s + 300) (Eq. 3, Eq. 8), not from the workbench."""
    a1, a2, b = theta
    gf_num, gf_den = np.asarray(d.G_f.gain, float), np.poly([complex(p) for p in d.G_f.poles]).real
    A_big = np.polymul(gf_den, [1.0, a1, a2, 0.0])
    B_big = np.atleast_1d(gf_num * b)
    return float(np.max(np.roots(np.polyadd(np.polymul(A_big, R), np.polymul(B_big, S))).real))


def test_an_rst_unstable_on_the_segment_is_refused(setup):
    d, _, E = setup
    th = np.array([[464.0, 119360.0, 4775.0]])
    t = np.arange(0.0, 4.0, H)
    y2 = [np.sin(2 * np.pi * 3.0 * t)]
    cs = np.linspace(0.8, 1.2, 41)          # the segment, densely (the predictor checks 5 + 1 points)
    found = False
    for k in (0.25, 0.4, 2.5, 4.0):         # RSTs solved for plants far from the estimate
        R, S, T, ok = rst_solve(k * th, d)
        assert ok[0]
        worst_pole = max(_poles_max_real(d, c * th[0], R[0], S[0]) for c in cs)
        if worst_pole > 0.0:                # unstable on the segment by the exact poles
            found = True
            passed, worst, m2 = E.passes(th, R, S, T, y2)
            assert not passed[0] and np.isinf(worst[0])
    assert found, "no RST unstable on the segment among the trial plants"
    # the RST solved at the estimate itself is stable on the whole segment (exact poles) and is judged
    R, S, T, _ = rst_solve(th, d)
    assert max(_poles_max_real(d, c * th[0], R[0], S[0]) for c in cs) < -0.2
    passed, worst, _ = E.passes(th, R, S, T, y2)
    assert np.isfinite(worst[0])


def test_the_predicted_responses_match_python_control(setup):
    d, K, E = setup
    th = np.array([464.0, 119360.0, 4775.0])
    R, S, T, _ = rst_solve(th[None, :], d)
    plant = control.tf([th[2]], [1.0, th[0], th[1], 0.0])
    Gf = control.tf([float(d.G_f.gain)], np.poly([complex(p) for p in d.G_f.poles]).real)
    rt = reference_tf(d, "eq2")
    Gref = control.tf(float(rt.gain) * np.poly([complex(z) for z in rt.zeros]).real,
                      np.poly([complex(p) for p in rt.poles]).real)
    Rt, St, Tt = (control.tf(np.asarray(v, float), [1.0]) for v in (R[0], S[0], T[0]))
    # u = (T x_ref - S G_f x_r) / R, x_r = G_p u
    xr_over_ref = Tt / Rt * control.feedback(plant, St * Gf / Rt)
    m, h = E.ratios(th, R[0], S[0], T[0])
    w = E.s.imag
    idx = np.searchsorted(w, 2 * np.pi * np.array([1.0, 5.0, 10.0, 20.0]))
    for i in idx:
        s = 1j * w[i]
        ref_m = 1.0 + s ** 2 * complex(Gref(s)) * complex(xr_over_ref(s))
        Kz = np.asarray(K(np.exp(s * K.dt)))       # discrete K at its own rate
        Gp = complex(plant(s))
        ref_h = 1.0 + s ** 2 * Gp * Kz[0, 1] / (1.0 - Gp * Kz[0, 0])
        # same formula by another route: equal to rounding (1e-9 relative)
        assert abs(m[i] - ref_m) <= 1e-9 * abs(ref_m)
        assert abs(h[i] - ref_h) <= 1e-9 * abs(ref_h)


def test_a_sine_s_predicted_ratio_is_the_response_at_its_frequency(setup):
    d, _, E = setup
    th = np.array([[464.0, 119360.0, 4775.0]])
    R, S, T, _ = rst_solve(th, d)
    t = np.arange(0.0, 6.0, H)
    f = 10.0                                 # on a bin of the 4 s record (0.25 Hz)
    Wt = E.weights(np.sin(2 * np.pi * f * t))
    m, h = E.ratios(th[0], R[0], S[0], T[0])
    pred = np.sqrt(np.sum(np.abs(m) ** 2 * Wt) / np.sum(np.abs(h) ** 2 * Wt))
    k = int(np.argmin(np.abs(E.s.imag - 2 * np.pi * f)))
    # the Hann window spreads the line over the two neighbouring bins (+-0.25 Hz), where the
    # responses differ from the line's by < 1 %
    assert pred == pytest.approx(abs(m[k]) / abs(h[k]), rel=0.01)
    assert E.weights(np.zeros(10)) is None   # less than MIN_RECORD_S: no prediction


@pytest.mark.slow   # a numpy run of 6 s (~30 s CPU) and a compiled library on a fresh cache
def test_the_compiled_loop_runs_engage_check_as_numpy_does(setup):
    """The test is evaluated by the engine between the library's chunks (a per-chunk parameter):
    the compiled run and the numpy reference switch at the same steps and agree on x''."""
    _, K, _ = setup
    d = load("designs/zhang2005_recommended.toml")
    assert d.supervisor.engage_check
    sc = Scenario(duration_s=6.0, step_s=H, environment=d.extra.get("environment"), theta0=(520.0, 100000.0, 4000.0),
                  disturbance=DisturbanceSpec(kind="sine", frequency_hz=(3.0,), amplitude_m_s2=(1.0,)))
    a = simulate_batch(d, [sc], controller=K, mode="hybrid", backend="numpy")[0]
    b = simulate_batch(d, [sc], controller=K, mode="hybrid", backend="compiled")[0]
    assert a.metrics["switch_times_s"] == b.metrics["switch_times_s"]
    # the compiled step is the same arithmetic without FMA: equal to rounding over 12000 steps
    assert np.max(np.abs(a.xdd - b.xdd)) <= 1e-8 * np.max(np.abs(a.xdd))


def test_hinf_s_predicted_ratio_of_a_sine_is_its_response_squared_there(setup):
    """``hinf_ms`` (``abort_predicted``'s record): H-inf's |1 + s^2 G_p K_2 / (1 - G_p K_1)|^2 at a
    sine's frequency, built here from python-control's K and the paper's plant (Eq. 3)."""
    _, K, E = setup
    th = np.array([464.0, 119360.0, 4775.0])
    t = np.arange(0.0, 6.0, H)
    f = 10.0                                 # on a bin of the 4 s record (0.25 Hz)
    q = E.hinf_ms(th[None, :], [np.sin(2 * np.pi * f * t)])
    s = 2j * np.pi * f
    Kz = np.asarray(K(np.exp(s * K.dt)))
    Gp = th[2] / (s ** 3 + th[0] * s ** 2 + th[1] * s)
    ref = abs(1.0 + s ** 2 * Gp * Kz[0, 1] / (1.0 - Gp * Kz[0, 0])) ** 2
    # the Hann window spreads the line over its neighbouring bins (+-0.25 Hz), where the response
    # differs from the line's by < 1 % (2 % in mean square)
    assert q[0] == pytest.approx(ref, rel=0.02)
    # no record yet: the "unknown" value, which never aborts (supervisor.guard_step)
    assert E.hinf_ms(th[None, :], [np.zeros(10)])[0] == UNSTABLE_M2


def test_refresh_gives_every_row_hinf_s_prediction_and_tests_only_rows_under_hinf(setup):
    d, _, E = setup
    th = np.array([[464.0, 119360.0, 4775.0]] * 2)
    R, S, T, _ = rst_solve(th, d)
    t = np.arange(0.0, 6.0, H)
    y2 = [np.sin(2 * np.pi * 10.0 * t)] * 2
    k0 = t.size
    pay, m2, qh = np.zeros(2), np.full(2, UNSTABLE_M2), np.full(2, UNSTABLE_M2)
    last = np.full(2, -10 ** 9)
    pay2, m22, qh2, changed = E.refresh(k0, np.array([0.0, 1.0]), (th, (R, S, T)), y2, last, pay, m2, qh)
    assert changed and np.all(last == k0)
    assert qh2 == pytest.approx(E.hinf_ms(th, y2))           # both rows, MRAC's too
    assert m22[0] < UNSTABLE_M2 and m22[1] == UNSTABLE_M2    # the engagement test: the row under H-inf only
    # without qh (abort_predicted off) the rows under MRAC are not touched and their clock stays
    last = np.full(2, -10 ** 9)
    out = E.refresh(k0, np.array([0.0, 1.0]), (th, (R, S, T)), y2, last, pay, m2)
    assert len(out) == 3 and last[1] == -10 ** 9


def _reference_refresh(E, k0, sigma, th, R, S, T, y2):
    """The refresh's outputs from the per-row definitions (:meth:`EngagePredictor.passes` and
    :meth:`EngagePredictor.hinf_ms`, one row and one record at a time, every bin evaluated)."""
    rows = np.flatnonzero(sigma < 0.5)
    rec = [np.asarray(y)[:k0] for y in y2]
    ok, worst, m2 = E.passes(th[rows], R[rows], S[rows], T[rows], [rec[b] for b in rows])
    return rows, ok, worst, m2, E.hinf_ms(th, rec)


def test_the_batched_refresh_gives_the_per_row_definitions_values(setup):
    """refresh evaluates all due rows at once (one FFT, one stability check, only the bins that
    carry each spectrum, the plant's polynomials per factor); the per-row definitions evaluate the
    product polynomials on every bin. Rows cover: stable and unstable RSTs on the segment, a
    non-finite RST, a record with a non-finite sample, a silent record, a short (zero-padded) record,
    lines, a multisine and broadband noise, rows under H-infinity and under MRAC."""
    d, _, E = setup
    rng = np.random.default_rng(7)
    B = 14
    th = np.array([464.0, 119360.0, 4775.0]) * rng.uniform(0.7, 1.3, (B, 3))
    R, S, T, _ = rst_solve(th, d)
    # RSTs solved far from the estimate (2.5 x and 4 x: unstable on the segment of the paper's
    # plant, as the test above finds by the exact poles), one non-finite
    th[:3] = [464.0, 119360.0, 4775.0]
    Rf, Sf, Tf, _ = rst_solve(th[:3] * np.array([[0.25], [2.5], [4.0]]), d)
    R[:3], S[:3], T[:3] = Rf, Sf, Tf
    R[3] = np.nan
    t = np.arange(0.0, 6.0, H)
    y2 = []
    for b in range(B):
        f = rng.uniform(0.5, 30.0, 3)
        y = np.sin(2 * np.pi * f[0] * t) + (b % 3 == 0) * 0.5 * np.sin(2 * np.pi * f[1] * t + 1.0)
        y = y + (b % 2) * 0.3 * rng.standard_normal(t.size)
        y2.append(y)
    y2[4] = y2[4].copy()
    y2[4][9000] = np.nan                # a faulty sample in the last 4 s
    y2[5] = np.zeros(t.size)            # nothing measured: no spectrum
    sigma = (np.arange(B) % 4 == 1).astype(float)       # some rows under MRAC
    for k0 in (t.size, int(2.5 / H)):   # a full 4 s record and a shorter one (its own window)
        E._stable.clear()
        rows, ok, worst, m2, qh = _reference_refresh(E, k0, sigma, th, R, S, T, y2)
        assert np.isfinite(worst).sum() >= 5 and np.isinf(worst).sum() >= 2    # both kinds of rows
        last = np.full(B, -10 ** 9)
        w_fast = np.full(B, np.inf)
        pay, m2f, qhf, _ = E.refresh(k0, sigma, (th, (R, S, T)), np.array(y2), last, np.zeros(B),
                                     np.full(B, UNSTABLE_M2), np.full(B, UNSTABLE_M2), w_fast)
        assert np.all(last == k0)
        # the stability verdicts and the "no test" rows are the same decisions: exact
        assert np.array_equal(np.isinf(w_fast[rows]), np.isinf(worst))
        assert np.array_equal(m2f[rows] == UNSTABLE_M2, m2 == UNSTABLE_M2)
        assert np.array_equal(qhf == UNSTABLE_M2, qh == UNSTABLE_M2)
        # the values: the same transfer functions in another order of the same products, and the
        # sums in another order: rounding (~1e-13 here, amplified where 1 + s^2 X is small, i.e.
        # at the well isolated bins); 1e-9 relative is far below anything the supervisor compares
        fin = np.isfinite(worst)
        np.testing.assert_allclose(w_fast[rows][fin], worst[fin], rtol=1e-9)
        np.testing.assert_allclose(m2f[rows], m2, rtol=1e-9)
        np.testing.assert_allclose(qhf, qh, rtol=1e-9)
        # pay is worst < margin: the same wherever worst is not within the tolerance of the margin
        clear = np.abs(worst - E.margin) > 1e-9 * E.margin
        assert np.array_equal(pay[rows][clear] > 0.5, ok[clear])


def test_a_draw_alone_runs_as_in_its_batch(setup):
    """engage_check's refreshes happen at the boundaries where a row's test is due, wherever the
    compiled library stops (it stops for the re-solves of every scenario of the batch): a draw of
    the default Monte Carlo run alone switches and isolates exactly as beside seven others (draw 5
    of the tuned design's validation draws switched at 1.254 s alone and 1.045 s in its batch when
    the refresh waited for the next stop)."""
    _, K, _ = setup
    d = load("designs/zhang2005_tuned.toml")
    spec = tuning_spec(d)
    specs = [parse_scenario(scenario_generator.to_table(s), f"montecarlo.{s.name}", s.name, d.plant)
             for s in (scenario_generator.generate(spec, d.plant, spec.seed, "validate", i) for i in range(8))]
    batch = run_specs(d, specs, K, backend="compiled")
    alone = run_specs(d, [specs[5]], K, backend="compiled")[0]
    assert alone["switch_times_s"] == batch[5]["switch_times_s"]
    assert alone["isolation"] == batch[5]["isolation"]      # a run does not depend on its batch: exact


def _x_rst(d, theta, R, S, T, ref, w):
    """The RST loop's x_r / z'' at ``w`` rad/s built here with python-control from the paper's
    blocks (Fig. 6: x_r = G_p u, u = (T r - S G_f x_r) / R, r = G_ref z''), not from the workbench."""
    a1, a2, b = theta
    s = 1j * w
    Gp = b / (s * (s * s + a1 * s + a2))
    Gf = complex(control.tf(float(d.G_f.gain), np.poly([complex(p) for p in d.G_f.poles]).real)(s))
    Gr = complex(control.zpk(list(ref.zeros), list(ref.poles), float(ref.gain))(s))
    Rv, Sv, Tv = (np.polyval(np.asarray(p, float), s) for p in (R, S, T))
    return Gp * Tv / Rv * Gr / (1.0 + Gp * Sv / Rv * Gf)


def test_engage_stroke_predicts_the_rst_s_x_r_of_a_sine(setup):
    """engage_stroke: the predicted mean square of x_r, var(z'') sum |X_RST|^2 S, for a sine of
    amplitude A on a bin (5 Hz, 0.25 Hz bins) is (A^2 / 2) |X_RST(j w)|^2 to within the Hann
    window's spread over the neighbouring bins (2 %: |X_RST| changes < 1 % per 0.25 Hz there); a
    threshold below the prediction refuses the engagement like an unstable RST (inf, UNSTABLE_M2),
    one above it passes as without the test."""
    d, K, _ = setup
    th = np.array([[464.0, 119360.0, 4775.0]])
    R, S, T, _ = rst_solve(th, d)
    t = np.arange(0.0, 4.0, H)
    A, f = 2.0, 5.0
    y2 = [A * np.sin(2 * np.pi * f * t)]
    ref = reference_tf(d, "eq2")
    want_rms = A / np.sqrt(2) * abs(_x_rst(d, th[0], R[0], S[0], T[0], ref, 2 * np.pi * f))
    E0 = EngagePredictor(d, K, H, ref, 0.0, 0.9)           # the estimate alone (no segment)
    ok0, worst0, m20 = E0.passes(th, R, S, T, y2)
    assert np.isfinite(worst0[0])
    lo = EngagePredictor(d, K, H, ref, 0.0, 0.9, stroke=0.98 * want_rms)
    hi = EngagePredictor(d, K, H, ref, 0.0, 0.9, stroke=1.02 * want_rms)
    ok, worst, m2 = lo.passes(th, R, S, T, y2)
    assert not ok[0] and np.isinf(worst[0]) and m2[0] == UNSTABLE_M2
    ok, worst, m2 = hi.passes(th, R, S, T, y2)
    assert ok[0] == ok0[0] and worst[0] == worst0[0] and m2[0] == m20[0]
    # the engine's batched refresh refuses and passes the same rows
    for E, refused in ((lo, True), (hi, False)):
        w = np.full(1, np.inf)
        pay, m2f, _ = E.refresh(t.size, np.zeros(1), (th, (R, S, T)), np.array(y2), np.full(1, -10 ** 9),
                                np.zeros(1), np.full(1, UNSTABLE_M2), worst=w)
        assert bool(np.isinf(w[0])) == refused and (m2f[0] == UNSTABLE_M2) == refused


def test_engage_stroke_needs_engage_check():
    text = read_text("designs/zhang2005.toml").replace("[supervisor]\n", "[supervisor]\nengage_stroke = 0.4\n", 1)
    with pytest.raises(DesignError, match="supervisor.engage_stroke"):
        loads(text)
