"""The compiled simulator (backend "compiled", workbench/sim/compiled.py and codegen.py)
against the numpy reference, casadi's virtual machine, its disk cache and its fallback.

The libraries go to the test session's cache folder ($WORKBENCH_CACHE_DIR, tests/conftest.py).
Horizons are 3.5 s: long enough for the first switch (0.5-1.0 s), a plant jump (moved to 2.0 s
in `jump`), the fault at 3.0 s and the RST re-solves between; the numpy reference steps at about
1x real time, so the named scenarios run as one numpy batch.
"""

import subprocess
import sys
from pathlib import Path

import control
import numpy as np
import pytest

from workbench.design.model import from_dict, load
from workbench.design.scenarios import TruthComponent, TruthSpec
from workbench.design.tuning import tuning_spec
from workbench.sim import Scenario, simulate_batch
from workbench.sim import engine
from workbench.sim.codegen import ROB_CALLBACK
from workbench.sim.hinf_ctrl import builtin_controller
from workbench.tune import scenarios as gen
from workbench.tune.evaluate import design_with
from tests.sim.paper_runs import D, K, T, needs_cc
from tests.sim.paper_runs import named as _named

pytest.importorskip("casadi")

ROOT = Path(__file__).resolve().parents[2]


def _rel(a, b):
    """max over the recorded signals of max|a - b| / max|b| (signals that are 0 throughout: absolute)."""
    worst = {}
    for k in b.series:
        scale = np.nanmax(np.abs(b.series[k])) or 1.0
        worst[k] = float(np.nanmax(np.abs(a.series[k] - b.series[k])) / scale)
    return max(worst.values()), worst


@pytest.fixture(scope="module")
def named_runs():
    scs = _named()
    ref = simulate_batch(D, scs, K, mode="hybrid", bumpless=True, backend="numpy")
    comp = simulate_batch(D, scs, K, mode="hybrid", bumpless=True, backend="compiled")
    return scs, ref, comp


@needs_cc
def test_compiled_equals_numpy_on_every_named_scenario(named_runs):
    """Relative agreement on every recorded signal and identical switch times. The bound is
    1e-12 except where the loop itself amplifies rounding: fig8 (theta_hat(0) = the truth: the
    estimator's unexcited direction) is reproduced by numpy itself only to ~3e-10 when the same
    run is stepped alone instead of in a batch (next test); `jump` measured 2.7e-12 (after the
    jump the estimator re-converges from a reset covariance)."""
    scs, ref, comp = named_runs
    assert [s.name for s in scs] == ["fig8", "fig11", "fig14", "jump", "fault"]
    tol = {"fig8": 2e-9, "jump": 1e-11}
    for sc, r, c in zip(scs, ref, comp):
        assert r.status == c.status == "ok", sc.name
        assert c.metrics["switch_times_s"] == r.metrics["switch_times_s"], sc.name
        assert len(r.metrics["switch_times_s"]) >= 1, sc.name           # the supervisor switched
        worst, per = _rel(c, r)
        assert worst <= tol.get(sc.name, 1e-12), (sc.name, worst, per)
    assert len(ref[3].metrics["switch_times_s"]) == 3                    # jump: MRAC, back to H-inf, MRAC


@needs_cc
@pytest.mark.slow
def test_numpy_alone_and_in_a_batch_agree_bit_for_bit_on_fig8(named_runs):
    """A row's numbers do not depend on its batch: numpy's matrix products are summed term by term
    per row (the compiled step's order), so fig8 simulated alone and in the named batch agree to
    the bit (they differed by more than 1e-12 while the products were BLAS calls over the batch),
    and the compiled row is within the stated 1e-9 of both."""
    scs, ref, comp = named_runs
    alone = simulate_batch(D, scs[:1], K, mode="hybrid", bumpless=True, backend="numpy")[0]
    spread, per = _rel(alone, ref[0])
    worst, _ = _rel(comp[0], ref[0])
    assert spread == 0.0, per
    assert worst <= 1e-9, worst


@needs_cc
def test_compiled_equals_numpy_on_a_mixed_batch():
    """A batch of generated tuning scenarios (sines, multisines, random bands; one or two jumps,
    some outside the plant box; wrong theta_hat(0)) in one run, each row against numpy's.
    Measured 2.5e-12 .. 1.4e-10 (largest on u_K / u_L right after a jump, when the estimator
    re-converges: the same amplification of rounding as fig8's); 1e-9 leaves a margin of 7 and
    still fails on any real difference of the loop (a wrong constant or branch moves u by 1e-3
    and more), and the switch times must be equal."""
    spec = tuning_spec(D)
    env = D.extra.get("environment")
    specs = [gen.generate(spec, D.plant, 0, "validate", i) for i in range(6)]
    assert any(gen.is_outside(s) for s in specs) and len({s.disturbance.kind for s in specs}) >= 2
    scs = [Scenario.from_spec(s, env).with_(duration_s=T) for s in specs]
    ref = simulate_batch(D, scs, K, mode="hybrid", backend="numpy")
    comp = simulate_batch(D, scs, K, mode="hybrid", backend="compiled")
    for sc, r, c in zip(scs, ref, comp):
        assert c.status == r.status
        assert c.metrics["switch_times_s"] == r.metrics["switch_times_s"], sc.name
        worst, per = _rel(c, r)
        assert worst <= 1e-9, (sc.name, worst, per)


@needs_cc
def test_compiled_matches_casadi_vm_and_is_independent_of_its_batch():
    """The library runs casadi's own generated code of the same step trace (no fused multiply-add)
    but re-solves the RST in its C of the traced workbench.sim.rst, where the VM path re-solves
    in numpy: the two agree to the compiled-vs-numpy tolerance (1e-9 relative, the stated bound of
    the one definition; measured ~1e-13 here) with identical switch times; and a scenario's run
    does not depend on the batch beside it (bit for bit: the same scalar C code on each row)."""
    scs = _named()[1:3]
    vm = simulate_batch(D, scs, K, bumpless=True, backend="casadi")
    comp = simulate_batch(D, scs, K, bumpless=True, backend="compiled")
    alone = simulate_batch(D, scs[1:], K, bumpless=True, backend="compiled")[0]
    for a, b in zip(comp, vm):
        assert a.metrics["switch_times_s"] == b.metrics["switch_times_s"]
        worst, per = _rel(a, b)
        assert worst <= 1e-9, (worst, per)
    for k in alone.series:
        np.testing.assert_array_equal(alone.series[k], comp[1].series[k], err_msg=k)


@needs_cc
def test_auto_is_compiled_with_a_compiler_and_bad_names_are_refused():
    assert engine.resolve_backend("auto") == "compiled"
    with pytest.raises(ValueError, match="backend"):
        engine.resolve_backend("fortran")


@needs_cc
def test_compiled_step_map_equals_the_numpy_step_on_states_of_every_named_scenario():
    """Like for like, without the loop's amplification of rounding: the library's step (its scalar
    path and its 4-lane vector path) applied to the SAME states, exogenous samples and per-chunk
    parameters as the numpy step gives the numpy step's next state and outputs to 1e-12 relative
    (per signal group: max |difference| / max |numpy value|; the traced graph groups a few sums
    and products otherwise than numpy's matrix products, so bitwise equality is not expected).
    The states are those of each named scenario's numpy run (hybrid mode) with H-inf active
    (0.4 s), after the switch to MRAC (1.1 s; fig8 starts converged) and after `jump`'s plant
    jump (2.3 s: the RST re-solved for the new plant, the covariance reset)."""
    from workbench.sim.compiled import ChunkOptions, LibraryState, compiled_runner, pack_params_batch
    from workbench.sim.ops import NUMPY
    from workbench.sim.scenario import exogenous
    from workbench.sim.step import EXO_NAMES, OUT_NAMES, loop_step

    scs = _named()
    worst = {}
    mrac_seen = False
    for T_s in (0.4, 1.1, 2.3):
        batch = [s.with_(duration_s=T_s, jumps=tuple(j for j in s.jumps if j.time_s < T_s),
                         faults=tuple(f for f in s.faults if f.time_s < T_s)) for s in scs]
        r = engine.run_batch(D, batch, K, mode="hybrid", bumpless=True, backend="numpy", record=False, schedule=True)
        L, s, P = r.loop, r.final_state, r.schedule.params[-1]
        Bn = len(batch)
        N = batch[0].n_steps
        mrac_seen |= bool(np.any(s["sigma"] > 0.5))
        # the exogenous samples of the step after the horizon (the same scenarios, one step longer)
        ex = [exogenous(sc.with_(duration_s=T_s + 2 * sc.step_s), D.supervisor.t_p) for sc in batch]
        jumped = any(len(sc.jumps) for sc in batch)
        xk = {k: np.array([[e[k][N] if k != "tick" else float(N % L.m_K == 0) for e in ex]]) for k in EXO_NAMES}
        want_s, want_o = loop_step(L, s, xk, P, NUMPY)
        runner = compiled_runner(L)
        for lanes in (False, True):
            rep = 4 if lanes else 1                       # 4 copies of a row: the vector path
            for b in range(Bn):
                sb = {k: np.repeat(v[:, b:b + 1], rep, axis=1) for k, v in s.items()}
                rows = np.repeat(pack_params_batch(P, Bn)[b:b + 1], rep, axis=0)
                Xs = [[np.array([xk[k][0, b]]) for _ in range(rep)] for k in EXO_NAMES]
                Xp = np.array([[a.ctypes.data for a in row] for row in Xs], dtype=np.uintp)
                O = np.zeros((len(OUT_NAMES), rep, 1))
                sn, n, _ = runner.run_chunks(sb, 0, 1, LibraryState(rows, np.zeros((rep, 3))),
                                             ChunkOptions(Xp, 1, np.array([0, 1], np.int64), np.zeros(2, np.uint8), O))
                assert n == 1
                for k in L.sizes:
                    ref = want_s[k][:, b]
                    for l in range(rep):
                        err = np.max(np.abs(sn[k][:, l] - ref)) / (np.max(np.abs(ref)) or 1.0)
                        worst[("state", k)] = max(worst.get(("state", k), 0.0), err)
                for j, k in enumerate(OUT_NAMES):
                    ref = float(np.asarray(want_o[k])[0, b])
                    err = float(np.max(np.abs(O[j, :, 0] - ref))) / (abs(ref) or 1.0)
                    worst[("out", k)] = max(worst.get(("out", k), 0.0), err)
        if T_s > 2:
            assert jumped
    assert mrac_seen
    bad = {k: v for k, v in worst.items() if not v <= 1e-12}
    assert not bad, bad


# -- the tuned recommended design on held-out scenario 273 (the compiled backend crashed there) ------
# The "tuned" entry of a tuning job of designs/zhang2005_recommended.toml: supervisor e1, e2 (m), t_p (s)
# and the G_m family parameters (log_omega_1, log_zeta_1, log_omega_2, log_zeta_2, log_p_1, log_p_2).
TUNED = (8.468584477298342e-05, 0.00010520370302142397, 0.759,
         (6.176052251951065, -0.199388059978684, 6.162445970188623, -0.40892532953045124, 0.0, 4.837229908784016))

# The scenario is built in a subprocess too: a crash of the library (SIGSEGV) then fails the test
# with the child's status instead of killing pytest. It writes its series and metrics to an .npz.
_CHILD = r"""
import sys, numpy as np, control
from workbench.design.model import from_dict, load
from workbench.design.tuning import tuning_spec
from workbench.sim import Scenario, simulate_batch
from workbench.sim.hinf_ctrl import builtin_controller
from workbench.tune import scenarios as gen
from workbench.tune.evaluate import design_with
e1, e2, t_p, gm, T, which, out = eval(sys.argv[1])
base = load("designs/zhang2005_recommended.toml")
# the design and scenario as when the crash was found: the default [tuning] section (the design's own
# now counts transients), the supervisor without the gate and the options added since (guard, check,
# abort: with them it does not switch on this scenario, and the test is of rst_max_step in the library)
raw = {k: v for k, v in base.raw.items() if k != "tuning"}
raw["supervisor"] = dict(raw["supervisor"], hinf_guard=False, engage_gate=False, engage_check=False, abort_margin=0.0,
                         abort_predicted=False, guard_reset=False, relock_move=0.0,
                         abort_since_jump=False, guard_data_s=0.0)
base = from_dict(raw)
spec = tuning_spec(base)
d = design_with(base, e1, e2, t_p, list(gm))
if which == "implementable":
    from workbench.pipeline import run
    K = run(base, riccati=False, analysis=False, validate=False).K_implementable
else:
    K = builtin_controller(base)
sc = Scenario.from_spec(gen.generate(spec, base.plant, spec.seed, "validate", 273), base.extra.get("environment"))
sc = sc.with_(duration_s=T) if T else sc
r = simulate_batch(d, [sc], controller=K, mode="hybrid", bumpless=True, backend="compiled")[0]
Kd = control.ss(K)
np.savez(out, status=r.status, rms_ratio=r.metrics["rms_ratio"], switch=np.array(r.metrics["switch_times_s"]),
         names=np.array(list(r.series)), KA=Kd.A, KB=Kd.B, KC=Kd.C, KD=Kd.D, Kdt=float(Kd.dt or 0.0),
         **{"s_" + k: v for k, v in r.series.items()})
"""


def _tuned_273(tmp_path, T, which):
    """(compiled run of the child as an npz, design, scenario, controller) of held-out scenario 273."""
    out = tmp_path / "compiled.npz"
    p = subprocess.run([sys.executable, "-c", _CHILD, repr((*TUNED, T, which, str(out)))], capture_output=True,
                       text=True, timeout=900, cwd=str(ROOT))
    assert p.returncode == 0, f"compiled run of scenario 273 failed (status {p.returncode}):\n{p.stderr[-3000:]}"
    z = np.load(out)
    raw = {k: v for k, v in load("designs/zhang2005_recommended.toml").raw.items() if k != "tuning"}   # as in _CHILD
    raw["supervisor"] = dict(raw["supervisor"], hinf_guard=False, engage_gate=False, engage_check=False, abort_margin=0.0,
                         abort_predicted=False, guard_reset=False, relock_move=0.0,
                         abort_since_jump=False, guard_data_s=0.0)
    base = from_dict(raw)
    spec = tuning_spec(base)
    sc = Scenario.from_spec(gen.generate(spec, base.plant, spec.seed, "validate", 273), base.extra.get("environment"))
    sc = sc.with_(duration_s=T) if T else sc
    K = control.ss(z["KA"], z["KB"], z["KC"], z["KD"], float(z["Kdt"]) or 0)
    return z, design_with(base, *TUNED[:3], list(TUNED[3])), sc, K


def _against_numpy(z, d, sc, K, tol):
    ref = simulate_batch(d, [sc], controller=K, mode="hybrid", bumpless=True, backend="numpy")[0]
    assert str(z["status"]) == ref.status == "ok"
    assert z["switch"].tolist() == ref.metrics["switch_times_s"] and len(ref.metrics["switch_times_s"]) >= 2
    worst = {}
    for k in ref.series:
        scale = np.nanmax(np.abs(ref.series[k])) or 1.0
        worst[k] = float(np.nanmax(np.abs(z["s_" + k] - ref.series[k])) / scale)
    assert max(worst.values()) <= tol, worst
    assert abs(float(z["rms_ratio"]) - ref.metrics["rms_ratio"]) <= tol * ref.metrics["rms_ratio"]
    return ref


@needs_cc
def test_compiled_runs_the_tuned_recommended_design_with_rst_max_step(tmp_path):
    """Regression (43f55fc .. af94967 crashed with SIGSEGV in wb_run): the recommended design sets
    [mrac] rst_max_step, so the RST re-solves stay in the engine (the library is called with
    resolve = 0 and no RST buffers), while the schedule log still records each chunk's theta_rst:
    the driver read theta_rst through the NULL pointer it had been given, and wrote the trigger
    verdicts to an array allocated only for its own re-solves. Held-out scenario 273 of the tuning
    job (a jump at 2.4 s outside the box, multisine), stepped here with the stand-in controller to
    2.5 s (just after the jump: the first switch to MRAC at 0.76 s, a held re-solve, the fall-back
    at 2.41 s), compiled in a subprocess against numpy. 1e-9 as for the other generated scenarios
    (measured 3e-11); past ~2.7 s this stand-in loop amplifies rounding (numpy run alone and in a
    batch of two differ by 3e-10 at 2.7 s and 0.2 at 3.5 s), so the horizon stops before."""
    z, d, sc, K = _tuned_273(tmp_path, 2.5, "builtin")
    assert d.mrac.rst_max_step > 0 and not d.supervisor.robust_check
    _against_numpy(z, d, sc, K, 1e-9)


@needs_cc
@pytest.mark.slow
def test_compiled_runs_scenario_273_of_the_tuning_job_like_numpy(tmp_path):
    """The reported run itself: the recommended design's own implementable controller (synthesized in
    the subprocess, ~14 s), the tuned supervisor and G_m, the whole 12 s horizon (numpy ~45 s here).
    H-inf alone saturates after the jump (RMS ratio ~200); compiled == numpy to 1e-9 (measured 4.3e-11,
    on u_L)."""
    z, d, sc, K = _tuned_273(tmp_path, None, "implementable")
    ref = _against_numpy(z, d, sc, K, 1e-9)
    assert ref.metrics["rms_ratio"] > 100


@needs_cc
def test_out_of_range_calls_are_refused_not_crashed():
    """The driver checks the indices it is given (chunk, bounds, output rows, buffers it needs) and
    returns an error status, which the runner raises as RuntimeError; the runner checks every
    buffer's shape against the library's sizes before the call (ValueError)."""
    from workbench.sim.compiled import ChunkOptions, LibraryState, compiled_runner, pack_params_batch
    from workbench.sim.step import EXO_NAMES, OUT_NAMES

    sc = _named()[2].with_(duration_s=0.05)
    r = engine.run_batch(D, [sc], K, mode="hybrid", backend="numpy", record=False, schedule=True)
    L, s, P = r.loop, r.final_state, r.schedule.params[-1]
    runner = compiled_runner(L)
    xs = [[np.zeros(10)] for _ in EXO_NAMES]
    Xp = np.array([[a.ctypes.data for a in row] for row in xs], dtype=np.uintp)
    # solved at the current estimate: no re-solve trigger at the chunk boundary, both chunks run
    th_now = np.ascontiguousarray(s["th"].T * np.array(L.theta_s))

    def call(N=10, bounds=(0, 5, 10), c=0, jump=None, O=None, log=None, theta_rst=None, o_rows=None):
        jump = np.zeros(len(bounds), np.uint8) if jump is None else jump
        opts = ChunkOptions(Xp, N, np.array(bounds, np.int64), jump, O, log=log,
                            **({} if o_rows is None else {"o_rows": o_rows}))
        return runner.run_chunks(s, c, 2, LibraryState(pack_params_batch(P, 1), th_now.copy(), theta_rst), opts)

    assert call()[1] == 2
    with pytest.raises(RuntimeError, match="index out of range"):
        call(c=2)                                           # chunk beyond the last
    with pytest.raises(RuntimeError, match="index out of range"):
        call(bounds=(0, 7, 5))                              # decreasing bounds
    with pytest.raises(ValueError, match="bounds end"):
        call(bounds=(0, 5, 11))                             # beyond the exogenous signals
    with pytest.raises(ValueError, match="log needs theta_rst"):
        call(log=np.zeros((2, 1, runner.npar + 3)))
    with pytest.raises(ValueError, match="log must be"):
        call(log=np.zeros((1, 1, runner.npar + 3)), theta_rst=np.zeros((1, 3)))
    with pytest.raises(ValueError, match="jump must be"):
        call(jump=np.zeros(2, np.uint8))
    with pytest.raises(ValueError, match="O must be"):
        call(O=np.zeros((len(OUT_NAMES), 1, 9)))
    rows = np.full(len(OUT_NAMES), -1, np.int64)
    rows[0] = 1                                             # O has one row only
    with pytest.raises(ValueError, match="output row"):
        call(O=np.zeros((1, 1, 10)), o_rows=rows)
    # the library's own checks, below the runner's: an output row beyond n_out is refused there too
    n = runner.fn(1, 10, np.array([0, 10], np.int64).ctypes.data, 1, 0, 1, None, None, None, None, None, None,
                  1e-3, 0.05, None, 0, None, None, None, None, rows.ctypes.data, 1, 0.0, 0.0, 5e-4,
                  ROB_CALLBACK(), None, None)
    assert n == -2                                          # NULL buffers: refused before any index
    log = np.zeros((2, 1, runner.npar + 3))
    assert call(log=log, theta_rst=np.full((1, 3), 7.0))[1] == 2
    np.testing.assert_array_equal(log[:, 0, -3:], 7.0)      # without re-solves it logs the caller's theta_rst


@needs_cc
def test_compiled_runs_a_batch_of_truth_plants_with_the_library_re_solving():
    """Regression: the re-solve self-check (run once per library, on 6 estimates of its own) built its
    parameter rows through the loop's plant discretization, which holds the batch's truth plants
    (one per scenario): a batch of truth plants of any other size than 6 failed with a numpy
    broadcasting error (the truth Monte Carlo of synthesize's validation, 8 draws). Two random
    truth plants of order 2 on the paper design (no rst_max_step: the library re-solves), 1.5 s
    (one of them switches to MRAC at 1.0 s), against numpy to 1e-11 as `jump` (measured 1.5e-12
    at 2.5 s: the estimator converges on a plant that is not in its model set, a little more
    sensitive to rounding than fig14 itself)."""
    base = _named()[2].with_(duration_s=1.5, metric_window_s=None)
    scs = [base.with_(truth=TruthSpec((TruthComponent(kind="random", delta_scale=0.5, order=2, seed=s),),
                                      name=f"random-{s}")) for s in (3, 4)]
    ref = simulate_batch(D, scs, K, mode="hybrid", backend="numpy")
    comp = simulate_batch(D, scs, K, mode="hybrid", backend="compiled")
    assert ref[1].metrics["switch_times_s"]                             # the MRAC and its re-solves ran
    for r, c in zip(ref, comp):
        assert r.status == c.status == "ok"
        assert c.metrics["switch_times_s"] == r.metrics["switch_times_s"]
        worst, per = _rel(c, r)
        assert worst <= 1e-11, (worst, per)


def test_the_deferred_box_projection_gives_the_whole_steps_numbers():
    """The compiled step evaluates the box projection (``[mrac] projection = "box"``) apart
    (compiled.split_step): the step without it, then the projection only where the estimate is not
    inside the box, ``x + 0`` where it is. Both, evaluated by casadi's virtual machine, against the
    whole traced step on the same inputs: bit for bit (the C of the same functions is what the
    library runs), on estimates inside the box and outside it."""
    import casadi as ca

    from workbench.sim.compiled import split_step, symbolic_step
    from workbench.sim.step import Loop

    d = load(ROOT / "designs" / "zhang2005_tuned.toml")
    assert d.mrac.projection == "box"
    L = Loop(d, K, 5e-4, mode="hybrid")
    whole, split = symbolic_step(L), split_step(L)
    assert split.block is not None and len(split.slots) == 3
    rng = np.random.default_rng(3)
    off = list(L.sizes).index("th")
    i_th = sum(list(L.sizes.values())[:off])
    seen = {True: 0, False: 0}
    for trial in range(40):
        S = rng.normal(size=whole.size1_in(0))
        S[i_th:i_th + 3] = rng.uniform(0.3, 1.7, 3)        # the box is 0.6 .. 1.4 of the nominal
        i_P = i_th + 3
        M = rng.normal(size=(3, 3))
        S[i_P:i_P + 9] = (M @ M.T + 0.1 * np.eye(3)).ravel()
        X = np.abs(rng.normal(size=whole.size1_in(1)))
        p = rng.normal(size=whole.size1_in(2))
        Sw, Ow = (np.asarray(v).ravel() for v in whole(S, X, p))
        Sm, Om, bin_, same = (np.asarray(v).ravel() for v in split.main(S, X, p))
        inside = bool(same[0] > 0.5)
        seen[inside] += 1
        val = Sm[list(split.slots)] + 0.0 if inside else np.asarray(split.block(bin_)).ravel()
        Sm[list(split.slots)] = val
        assert np.array_equal(Ow, Om, equal_nan=True)
        assert np.array_equal(Sw, Sm, equal_nan=True), (trial, inside)
    assert seen[True] and seen[False], seen
    assert isinstance(split.main, ca.Function)


@needs_cc
def test_compiled_and_numpy_agree_to_1e_9_on_draws_of_the_default_monte_carlo():
    """The stated tolerance of the one definition of the step: on draws of the default Monte Carlo
    (the tuned design's held-out draws, here with the stand-in controller and stopped at 2 s, before
    their plant jumps) the
    compiled and numpy runs have the same switch times and every recorded signal and metric within
    1e-9 relative. Why 1e-9 holds and is not loose: the trace is built without casadi's on-the-fly
    simplifications (``c1 (c2 x) -> (c1 c2) x``, ``(x + y) - y -> x``: not IEEE-exact) and numpy
    sums its matrix products term by term in casadi's ``mtimes`` order, so both evaluate the same
    IEEE operations in the same order (measured: 0 difference on all four draws, and on
    validate-0051 over its whole 15 s with the design's own controller); the margin is for libm's
    exp/log, which numpy and C may round differently by an ulp. Draw validate-0051 is the one whose
    runs drifted apart before: with casadi's simplifications and BLAS's sums its signals differed by
    1.9e-9 at 2 s here (1.25e-9 at 2 s and 1.3e-8 at 15 s with the design's own controller), so this
    horizon fails on that regression (checked on the previous library)."""
    d = load(ROOT / "designs" / "zhang2005_tuned.toml")
    Kb = builtin_controller(d)
    spec = tuning_spec(d)
    env = d.extra.get("environment")
    draws = [51, 0, 1, 2]
    scs = [Scenario.from_spec(gen.generate(spec, d.plant, spec.seed, "validate", i), env) for i in draws]
    scs = [s.with_(duration_s=2.0, metric_window_s=(1.0, 2.0), jumps=tuple(j for j in s.jumps if j.time_s < 2.0))
           for s in scs]
    ref = simulate_batch(d, scs, Kb, mode="hybrid", backend="numpy")
    comp = simulate_batch(d, scs, Kb, mode="hybrid", backend="compiled")
    for i, r, c in zip(draws, ref, comp):
        assert r.status == c.status == "ok", i
        assert c.metrics["switch_times_s"] == r.metrics["switch_times_s"], i
        worst, per = _rel(c, r)
        assert worst <= 1e-9, (i, worst, per)
        for k, v in r.metrics.items():
            if isinstance(v, float) and np.isfinite(v) and k != "wall_seconds":
                assert abs(c.metrics[k] - v) <= 1e-9 * abs(v), (i, k, c.metrics[k], v)
