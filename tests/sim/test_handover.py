"""The hand-over's reference conditioning, the P-weighted
projection of the estimates, the immediate fallback and the performance
monitor, with their design keys."""

from dataclasses import replace

import numpy as np
import pytest

from workbench.cli.simulate import load_controller
from workbench.design.model import load, loads, read_text
from workbench.design.scenarios import DisturbanceSpec, EnvironmentSpec, JumpSpec
from workbench.errors import DesignError
from workbench.sim import Scenario, simulate_batch
from workbench.sim.compiled import symbolic_step
from workbench.sim.hinf_ctrl import builtin_controller
from workbench.sim.mrac import project_box, rst_blocks, rst_robust, rst_solve
from workbench.sim.ops import NUMPY, CasadiOps
from workbench.sim.step import Loop, loop_step
from workbench.sim.supervisor import jump_detected, performance_step, supervisor_step

D = load("designs/zhang2005.toml")
K = builtin_controller(D)
H = 5e-4
BOX = ((0.6 * 464.0, 1.4 * 464.0), (0.6 * 119360.0, 1.4 * 119360.0), (0.6 * 4775.0, 1.4 * 4775.0))


def _hinf_loop(design, r0, rate):
    """H-inf active right after an MRAC -> H-inf switch at t0 = 0 with r1(t0) = r0 and
    r1's rate at the switch = rate (m/s): the conditioning signal fed to H-inf for 1 s."""
    L = Loop(design, K, H, mode="hinf")
    th = np.array([design.plant.theta])
    s = L.initial_state(th)
    s["rK"][:] = r0
    s["rKp"][:] = r0 - rate * H
    R, S, T, ok = rst_solve(th, design)
    P = L.params(th, rst_blocks(R, S, T, H), ok)
    x = {k: np.zeros((1, 1)) for k in ("zdd", "n1", "n2", "bear", "bear_acc", "win_end", "tick")}
    x["ok1"] = x["ok2"] = np.ones((1, 1))
    x["tick"] = np.ones((1, 1))
    rs = []
    for _ in range(2000):
        s, _o = loop_step(L, s, x, P, NUMPY)
        rs.append(float(s["rK"][0, 0]))
    return np.array(rs)


def test_exponential_handover_never_exceeds_r1_t0():
    """The paper's r1(t0) e^{-lambda (t - t0)} (the default): whatever r1's rate at the switch
    (here the 2 mm reference moving at 1 m/s, the order seen in the traced divergences), the
    reference fed to H-inf never exceeds |r1(t0)| and decays at lambda."""
    assert D.bumpless.conditioning_to_hinf == "exponential"
    r0 = 2e-3
    for rate in (-1.0, 0.0, 1.0):
        r = _hinf_loop(D, r0, rate)
        assert np.max(np.abs(r)) <= abs(r0) * (1 + 1e-12)
        assert r[-1] == pytest.approx(r0 * np.exp(-D.bumpless.lam * 2000 * H), rel=1e-9)


def test_double_pole_option_overshoots():
    """The double-pole continuation (option "double_pole") extrapolates r1's rate: with the
    same 2 mm at 1 m/s it reaches (1 + rate/(lambda r0)) r0 e^{-1}-like peaks far beyond r1(t0):
    here ~37 mm, the runaway of the traced held-out divergences."""
    Dd = replace(D, bumpless=replace(D.bumpless, conditioning_to_hinf="double_pole"))
    r = _hinf_loop(Dd, 2e-3, 1.0)
    peak = np.max(np.abs(r))
    # continuous double pole: r(t) = (r0 + (rate + lam r0) t) e^{-lam t}, peak at t* = 1/lam - r0/(rate + lam r0)
    lam, r0, v = D.bumpless.lam, 2e-3, 1.0
    ts = 1 / lam - r0 / (v + lam * r0)
    assert peak > 10 * r0
    assert peak == pytest.approx((r0 + (v + lam * r0) * ts) * np.exp(-lam * ts), rel=2e-2)


def _random_problem(seed, B=64):
    rng = np.random.default_rng(seed)
    th = rng.uniform(-0.5, 2.5, (3, B))
    Ps = []
    for _ in range(B):
        Q = np.linalg.qr(rng.normal(size=(3, 3)))[0]
        ev = 10 ** rng.uniform(-4, 4, 3)
        Ps.append((Q * ev) @ Q.T)
    return th, Ps, np.stack([p.reshape(9) for p in Ps], 1)


def test_projection_is_the_p_weighted_minimum():
    """project_box = argmin over the box of (t - th)^T P^-1 (t - th): never worse than a
    bound-constrained QP solver, in the box, unchanged inside, and equal in casadi."""
    from scipy.optimize import minimize
    import casadi as ca

    lo, hi = (0.6, 0.6, 0.6), (1.4, 1.4, 1.4)
    th, Ps, P = _random_problem(1)
    out = project_box(th, P, lo, hi, NUMPY)
    assert np.all(out >= 0.6 - 1e-12) and np.all(out <= 1.4 + 1e-12)
    for b in range(th.shape[1]):
        Hm, x0 = np.linalg.inv(Ps[b]), th[:, b]
        r = minimize(lambda x: (x - x0) @ Hm @ (x - x0), np.clip(x0, 0.6, 1.4), jac=lambda x: 2 * Hm @ (x - x0),
                     bounds=[(0.6, 1.4)] * 3, method="L-BFGS-B", options=dict(ftol=1e-15, gtol=1e-12))
        J = (out[:, b] - x0) @ Hm @ (out[:, b] - x0)
        assert J <= r.fun * (1 + 1e-6) + 1e-12
    inside = np.full((3, 4), 1.0)
    assert np.array_equal(project_box(inside, P[:, :4], lo, hi, NUMPY), inside)
    # not plain clipping: a correlated P moves the free coordinates too
    Pc = np.array([[1.0, 0.9, 0.0], [0.9, 1.0, 0.0], [0.0, 0.0, 1.0]]).reshape(9, 1)
    o = project_box(np.array([[0.2], [1.0], [1.0]]), Pc, lo, hi, NUMPY)
    assert o[0, 0] == pytest.approx(0.6) and o[1, 0] == pytest.approx(1.0 + 0.9 * 0.4)
    x, p = ca.SX.sym("x", 3), ca.SX.sym("p", 9)
    f = ca.Function("f", [x, p], [project_box(x, p, lo, hi, CasadiOps())])
    oc = np.hstack([np.array(f(th[:, b], P[:, b])) for b in range(th.shape[1])])
    assert np.max(np.abs(oc - out)) < 1e-12
    fs = ca.Function("fs", [x, p], [project_box(x, p, lo, hi, CasadiOps(sharpness=1e3))])
    os_ = np.hstack([np.array(fs(th[:, b], P[:, b])) for b in range(8)])
    assert np.all(np.isfinite(os_))


def _jump_scenario(duration=3.0, t_jump=1.2):
    return Scenario(duration_s=duration, step_s=H, theta0=(464.0 * 1.2, 119360.0 * 0.8, 4775.0 * 1.25),
                    disturbance=DisturbanceSpec(kind="multisine", frequency_hz=(3.0, 10.0), amplitude_m_s2=(1.0, 1.0)),
                    environment=EnvironmentSpec(lvdt_noise_std_m=5e-7, accel_noise_std_m_s2=5e-3),
                    jumps=(JumpSpec(time_s=t_jump, a1=0.6 * 464.0, a2=1.35 * 119360.0, b=0.65 * 4775.0),), noise_seed=4)


def test_projection_keeps_estimates_in_box():
    Dp = replace(D, mrac=replace(D.mrac, projection="box", theta_box=BOX))
    r0, r1 = simulate_batch(D, [_jump_scenario()], controller=K, mode="hybrid", backend="casadi")[0], \
        simulate_batch(Dp, [_jump_scenario()], controller=K, mode="hybrid", backend="casadi")[0]
    for name, (lo, hi) in zip(("a1_hat", "a2_hat", "b_hat"), BOX):
        v = r1.series[name][1:]
        assert np.all(v >= lo * (1 - 1e-9)) and np.all(v <= hi * (1 + 1e-9)), name
    # without projection this scenario's estimates do leave the box after the jump
    assert any(np.any((r0.series[n] < lo * 0.99) | (r0.series[n] > hi * 1.01))
               for n, (lo, hi) in zip(("a1_hat", "a2_hat", "b_hat"), BOX))


def _sup(sig, run, e_max):
    return {k: np.array([[v]]) for k, v in (("e_f", 0.0), ("run", run), ("e_max", e_max), ("sigma", sig))}


def test_immediate_fallback_inside_the_window():
    """Under MRAC, |e_f| above e2 mid-window: the paper's supervisor keeps MRAC until the window
    end, the immediate fallback leaves at once; MRAC comes back only after a full window < e1."""
    e1, e2 = D.supervisor.e1, D.supervisor.e2
    base = dict(a_f=0.0, e1=e1, e2=e2, lock=-1, e_scale=1e-5)
    big = np.array([[3 * e2]])
    s_paper = supervisor_step(_sup(1.0, 0.0, 0.5 * e1), big, 0.0, 0.0, base, NUMPY)
    s_imm = supervisor_step(_sup(1.0, 0.0, 0.5 * e1), big, 0.0, 0.0, dict(base, immediate=True), NUMPY)
    assert s_paper["sigma"][0, 0] == 1.0 and s_imm["sigma"][0, 0] == 0.0
    # rest of the window quiet: at its end e_max = 3 e2 > e2 keeps H-inf
    p = dict(base, immediate=True)
    s = s_imm
    for k in range(5):
        s = supervisor_step(s, np.array([[0.1 * e1]]), float(k == 4), 0.0, p, NUMPY)
    assert s["sigma"][0, 0] == 0.0
    # a full quiet window (< e1) brings MRAC back at its end, not before
    for k in range(5):
        s = supervisor_step(s, np.array([[0.1 * e1]]), float(k == 4), 0.0, p, NUMPY)
        assert s["sigma"][0, 0] == (1.0 if k == 4 else 0.0)


def test_immediate_fallback_in_the_loop():
    """In a simulated jump the immediate fallback leaves MRAC before the window end the paper's
    supervisor waits for."""
    Di = replace(D, supervisor=replace(D.supervisor, immediate_fallback=True))
    ra = simulate_batch(D, [_jump_scenario()], controller=K, mode="hybrid", backend="casadi")[0]
    rb = simulate_batch(Di, [_jump_scenario()], controller=K, mode="hybrid", backend="casadi")[0]
    t = ra.t
    tp = D.supervisor.t_p

    def first_drop(sig):
        k = np.flatnonzero((t > 1.2) & (np.diff(sig, prepend=sig[0]) < 0))
        return t[k[0]] if k.size else np.inf
    ta, tb = first_drop(ra.series["sigma"]), first_drop(rb.series["sigma"])
    assert ra.series["sigma"][int(1.15 / H)] == 1.0            # MRAC in before the jump
    assert tb < ta and tb - 1.2 < tp
    assert abs(ta / tp - round(ta / tp)) < 2 * H / tp           # the paper's: at a window end


def test_performance_monitor_locks_out_until_a_jump():
    p = dict(pm_a=0.0, pm_margin2=1.21, pm_settle=0.0, h=H)
    one = lambda v: np.array([[v]])
    s = {"pm_x": one(0.0), "pm_z": one(0.0), "pm_q": one(0.0), "pm_t": one(0.0), "pm_lock": one(0.0),
         "sigma": one(0.0)}
    # under H-inf: x''/z'' = 0.5 -> q_H = 0.25
    s2, sig = performance_step(s, one(0.5), one(1.0), one(1.0), one(0.0), p, NUMPY)
    assert s2["pm_q"][0, 0] == pytest.approx(0.25) and sig[0, 0] == 1.0
    # under MRAC, ratio 0.52 (within 10 %) keeps MRAC; 0.6 falls back and locks out
    s2["sigma"] = one(1.0)
    s3, sig = performance_step(s2, one(0.52), one(1.0), one(1.0), one(0.0), p, NUMPY)
    assert sig[0, 0] == 1.0
    s3, sig = performance_step(s2, one(0.6), one(1.0), one(1.0), one(0.0), p, NUMPY)
    assert sig[0, 0] == 0.0 and s3["pm_lock"][0, 0] == 1.0
    s3["sigma"] = one(0.0)
    s4, sig = performance_step(s3, one(0.5), one(1.0), one(1.0), one(0.0), p, NUMPY)
    assert sig[0, 0] == 0.0                                       # locked out
    s4["sigma"] = one(0.0)
    s5, sig = performance_step(s4, one(0.5), one(1.0), one(1.0), one(1.0), p, NUMPY)
    assert sig[0, 0] == 1.0 and s5["pm_lock"][0, 0] == 0.0       # a detected jump resets it


def test_all_options_agree_numpy_casadi_and_smooth_builds():
    """Every option in the three ops backends: numpy exact == casadi exact (0.6 s with a jump),
    and the smooth op set (tune/relaxed.py) traces the step."""
    Da = replace(D, mrac=replace(D.mrac, projection="box", theta_box=BOX, regressor_root=20.0, rst_max_step=0.02),
                 supervisor=replace(D.supervisor, immediate_fallback=True, performance_monitor=True, t_p=0.1,
                                    robust_check=True))
    sc = _jump_scenario(0.6, 0.3)
    rn = simulate_batch(Da, [sc], controller=K, mode="hybrid", backend="numpy")[0]
    rc = simulate_batch(Da, [sc], controller=K, mode="hybrid", backend="casadi")[0]
    for n in ("u", "x_r", "sigma", "a1_hat", "b_hat"):
        a, b = rn.series[n], rc.series[n]
        assert np.allclose(a, b, rtol=1e-6, atol=1e-9 * max(1.0, np.max(np.abs(a)))), n
    L = Loop(Da, K, H, mode="hybrid")
    F = symbolic_step(L, CasadiOps(sharpness=50.0))
    assert F.n_in() == 3


def test_design_keys_are_validated_with_key_paths():
    text = read_text("designs/zhang2005.toml")
    cases = [("[bumpless]", "conditioning_to_hinf = \"linear\"", "bumpless.conditioning_to_hinf"),
             ("[mrac]", "projection = \"clip\"", "mrac.projection"),
             ("[mrac]", "theta_box = [[1.0, 2.0]]", "mrac.theta_box"),
             ("[mrac]", "projection = \"box\"\ntheta_box = [[500.0, 600.0], [6e4, 2e5], [3e3, 7e3]]", "mrac.theta_box"),
             ("[supervisor]", "immediate_fallback = 1", "supervisor.immediate_fallback"),
             ("[supervisor]", "perf_margin = -1.0", "supervisor.perf_margin")]
    for sec, line, path in cases:
        with pytest.raises(DesignError) as ei:
            loads(text.replace(sec + "\n", sec + "\n" + line + "\n", 1))
        assert path in str(ei.value), (line, str(ei.value))
    # the box defaults to the [tuning] ranges
    d = loads(text.replace("[mrac]\n", "[mrac]\nprojection = \"box\"\n", 1) + "\n[tuning]\nb = [0.5, 1.5]\n")
    assert d.mrac.theta_box[2] == pytest.approx((0.5 * 4775.0, 1.5 * 4775.0))
    assert d.mrac.theta_box[0] == pytest.approx((0.6 * 464.0, 1.4 * 464.0))


def test_paper_and_recommended_design_files():
    p = load("designs/zhang2005.toml")
    assert (p.mrac.projection, p.supervisor.immediate_fallback, p.supervisor.performance_monitor,
            p.bumpless.conditioning_to_hinf) == ("none", False, False, "exponential")
    r = load("designs/zhang2005_recommended.toml")
    assert r.mrac.projection == "box" and r.supervisor.immediate_fallback and r.supervisor.performance_monitor


def test_robust_check_along_the_c_theta_direction():
    """rst_robust: the RST of the nominal estimate passes; the closed-loop root criterion is
    Re s < -margin (the A_m pole at -1 rad/s fails a 2 rad/s margin); an estimate collapsed
    far along theta -> c theta (0.1 theta, outside the box: what the paper's LSE gives right after
    a jump) is stable on its own plant but fails on the box segment c theta_hat.
    Measured: inside the box every RST passes on its own segment (2000 random estimates), so with
    projection the check adds nothing along this direction."""
    th = np.array([D.plant.theta, 0.1 * np.array(D.plant.theta)])
    R, S, T, ok = rst_solve(th, D)
    assert ok.all()
    rob = rst_robust(R, S, th, D, BOX)
    assert rob[0] and not rob[1]
    assert not rst_robust(R[:1], S[:1], th[:1], D, BOX, margin=2.0)[0]
    own = tuple((0.1 * t * (1 - 1e-9), 0.1 * t * (1 + 1e-9)) for t in D.plant.theta)
    assert rst_robust(R[1:], S[1:], th[1:], D, own)[0]


def test_rst_max_step_holds_a_fast_estimate_move():
    """Under MRAC, an estimate moving faster than rst_max_step per re-solve is not applied and
    the supervisor falls back (the hold flag marks the window above e2)."""
    e1, e2 = D.supervisor.e1, D.supervisor.e2
    p = dict(a_f=0.0, e1=e1, e2=e2, lock=-1, e_scale=1e-5)
    s = _sup(1.0, 0.0, 0.5 * e1)
    sn = supervisor_step(s, np.array([[0.1 * e1]]), 0.0, 0.0, p, NUMPY, hold=np.array([[1.0]]))
    assert sn["sigma"][0, 0] == 0.0 and sn["run"][0, 0] > e2
    assert jump_detected(s, sn, 0.0, p, NUMPY)[0, 0] == 1.0          # -> covariance reset


def _steps(L, design, n, f_hz=5.0, amp=1.0, t_p=0.05):
    """``n`` steps of ``L`` on the nominal plant with its exact estimates, a sine of the base
    acceleration, no noise, window ends every ``t_p``: per step (sigma, u, xK, x_r)."""
    th = np.array([design.plant.theta])
    s = L.initial_state(th)
    R, S, T, ok = rst_solve(th, design)
    P = L.params(th, rst_blocks(R, S, T, H), ok)
    x = {k: np.zeros((1, 1)) for k in ("n1", "n2", "bear", "bear_acc")}
    x["ok1"] = x["ok2"] = x["tick"] = np.ones((1, 1))
    m = int(round(t_p / H))
    out = []
    for k in range(n):
        x["zdd"] = np.array([[amp * np.sin(2 * np.pi * f_hz * k * H)]])
        x["win_end"] = np.array([[1.0 if (k + 1) % m == 0 else 0.0]])
        sig = float(s["sigma"][0, 0])
        s, o = loop_step(L, s, x, P, NUMPY)
        out.append((sig, float(o["u"][0, 0]), s["xK"][:, 0].copy(), float(o["x_r"][0, 0])))
    return out


def test_observer_handback_holds_the_state_hinf_would_have_had():
    # the paper's H-inf controller (the golden one): the stand-in's states see only the accelerometer
    Kp = load_controller("tests/end_to_end/golden/controller.json")
    """[bumpless] handback = "observer": on the nominal plant (the model of the difference is then
    exact) the latent H-inf controller's state equals, at every step and whatever the switches,
    that of H-inf alone on the same scenario: the loop is linear without saturation, so the plant's
    state is H-inf alone's plus the response to the control's difference, which the model removes
    from the LVDT signal the controller sees. The MRAC must be on for a part of the run and its
    control differ from H-inf's (otherwise the identity is empty). Tolerance 1e-8 of the state's
    largest entry: round-off of ~4000 steps of two recursions in different operation orders."""
    Do = replace(D, bumpless=replace(D.bumpless, handback="observer"))
    n = 4000
    hyb = _steps(Loop(Do, Kp, H, mode="hybrid"), Do, n)
    ref = _steps(Loop(Do, Kp, H, mode="hinf"), Do, n)
    on = np.array([h[0] for h in hyb]) > 0.5
    assert 0.1 * n < on.sum() < n     # switched to MRAC, on for a part of the run
    du = np.abs(np.array([h[1] for h in hyb]) - np.array([r[1] for r in ref]))
    assert du[on].max() > 1e-2        # MRAC's control is not H-inf's (V)
    xk_h, xk_r = np.array([h[2] for h in hyb]), np.array([r[2] for r in ref])
    assert np.max(np.abs(xk_h - xk_r)) <= 1e-8 * np.max(np.abs(xk_r))
    # with the paper's latent loop the controller's state is not H-inf alone's (the test can fail)
    lat = _steps(Loop(D, Kp, H, mode="hybrid"), D, n)
    assert np.max(np.abs(np.array([h[2] for h in lat]) - xk_r)) > 1e-3 * np.max(np.abs(xk_r))


def test_handback_key_default_and_errors():
    """The paper's designs keep the latent loop (no difference model in the loop's state); a wrong
    value names its key; a [plant.model] design is refused with a reason."""
    assert D.bumpless.handback == "latent"
    assert "xd" not in Loop(D, K, H, mode="hybrid").sizes
    Do = replace(D, bumpless=replace(D.bumpless, handback="observer"))
    assert "xd" in Loop(Do, K, H, mode="hybrid").sizes
    assert "xd" not in Loop(Do, K, H, mode="hinf").sizes     # H-inf alone is never changed
    text = read_text("designs/zhang2005.toml").replace("lambda = 10.0", "lambda = 10.0\nhandback = \"exact\"", 1)
    with pytest.raises(DesignError, match="bumpless.handback"):
        loads(text)
