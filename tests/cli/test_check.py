"""`python -m workbench check` on every design in designs/, and its exit
code on a deliberately failing requirement."""

from pathlib import Path

import pytest

from workbench.cli import check
from workbench.design.model import Requirement
from workbench.errors import DesignError

ROOT = Path(__file__).resolve().parents[2]
DESIGNS = sorted((ROOT / "designs").glob("*.toml"))
# The fourth-order (servo-valve pole) designs: a check is ~1 min (their synthesis and mu
# analysis have no cached controller to start from), so slow.
# Skogestad & Postlethwaite's p. 325: its [requirements] read the D-K keys, so check runs the D-K
# iteration (~7 min CPU on this machine, most of the default run's budget): slow.
# Barros' mixed-mu design: its check runs the D-G LMI upper bound of mixed mu over the whole grid and
# certifies it (327 s of one CI worker, the default run's longest test by 4x): slow.
LONG = {"skogestad_p325", "zhang2005_valve", "zhang2005_valve_recommended", "barros_mixed_mu"}
CASES = [pytest.param(p, marks=[pytest.mark.slow] if p.stem in LONG else [], id=p.stem) for p in DESIGNS]


@pytest.mark.parametrize("path", CASES)
def test_every_design_passes_its_requirements_and_baseline(path, capsys):
    rc = check.main([str(path)])
    out, err = capsys.readouterr()
    assert rc == 0, out + err
    assert "FAIL" not in out


def test_failing_requirement_exits_1_and_names_it(tmp_path, capsys):
    text = (ROOT / "designs" / "zhang2005.toml").read_text()
    text = text.replace("mu_upper_peak_max = 1.0", "mu_upper_peak_max = 0.5", 1)
    text = text.replace("disk_margin_min = 0.5", "disk_margin_min = 1.5", 1)
    p = tmp_path / "strict.toml"
    p.write_text(text)
    rc = check.main([str(p), "--no-baseline"])
    out, err = capsys.readouterr()
    assert rc == 1
    assert "mu_upper_peak_max" in err and "disk_margin_min" in err
    assert "gamma_max" not in err  # the passing ones are not named as failures
    assert out.count("FAIL") == 2


def test_compare_against_baseline_tolerances():
    rep = {"gamma": 1.0, "controller_order": 16, "mu_upper_peak": 0.9}
    base = {"metrics": {"gamma": 0.995, "controller_order": 15, "mu_upper_peak": 0.9}, "rtol": {"gamma": 0.01}}
    rows = {r.name: r for r in check.compare(rep, [Requirement("gamma", 0.99, "max")], base)}
    assert not rows["gamma_max"].passed
    assert rows["gamma"].passed                  # 0.5 % off, tolerance 1 %
    assert not rows["controller_order"].passed   # integers must match exactly
    assert rows["mu_upper_peak"].passed


def test_bad_baseline_file_exit_2(tmp_path, capsys):
    b = tmp_path / "b.json"
    b.write_text("{not json")
    rc = check.main([str(ROOT / "designs" / "zhang2005.toml"), "--baseline", str(b)])
    assert rc == 2
    assert "baseline is not valid JSON" in capsys.readouterr().err


def test_requirements_on_any_nested_metric_and_a_missing_one():
    rep = {"gamma": 0.9, "margins": {"measured_outputs": {"multiloop": {"disk_margin": 0.7}},
                                     "control_inputs": {"loop_at_a_time": {"u": {"phase_margin_deg": "inf"}}}},
           "dk": {"iterations": [{"gamma": 1.2}]}, "gamma_riccati": None, "mu_status": "ok"}
    reqs = [Requirement("margins.measured_outputs.multiloop.disk_margin", 0.5, "min"),
            Requirement("margins.control_inputs.loop_at_a_time.u.phase_margin_deg", 30.0, "min"),
            Requirement("dk.iterations.0.gamma", 1.0, "max"),
            Requirement("gamma_riccati", 1.0, "max")]
    rows = {r.name: r for r in check.compare(rep, reqs, None)}
    assert rows["margins.measured_outputs.multiloop.disk_margin_min"].passed
    assert rows["margins.control_inputs.loop_at_a_time.u.phase_margin_deg_min"].passed   # "inf" is a number
    assert not rows["dk.iterations.0.gamma_max"].passed and rows["dk.iterations.0.gamma_max"].value == 1.2
    # present but not computed in this run: a failed check, not an error
    assert not rows["gamma_riccati_max"].passed and rows["gamma_riccati_max"].value is None
    with pytest.raises(DesignError) as ei:
        check.compare(rep, [Requirement("margins.measured_outputs.multiloop.disk_margn", 0.5, "min")], None)
    assert ei.value.path == "requirements.margins.measured_outputs.multiloop.disk_margn_min"
    assert "margins.measured_outputs.multiloop.disk_margin" in str(ei.value)     # the close match offered
    with pytest.raises(DesignError, match="not a number"):
        check.compare(rep, [Requirement("mu_status", 1.0, "max")], None)
    # a baseline reads nested metrics the same way
    base = {"metrics": {"margins.measured_outputs.multiloop.disk_margin": 0.71}, "rtol": {}}
    assert check.compare(rep, [], base)[0].passed                                # 1.4 % off, default 2 %


def test_unknown_metric_is_a_design_error_naming_the_requirement(tmp_path, capsys):
    text = (ROOT / "designs" / "zhang2005.toml").read_text()
    text = text.replace("gamma_max = 1.0", "gamma_max = 1.0\nrobust_stabilty_margin_min = 1.0", 1)
    p = tmp_path / "typo.toml"
    p.write_text(text)
    rc = check.main([str(p), "--no-baseline"])
    err = capsys.readouterr().err
    assert rc == 2
    assert "requirements.robust_stabilty_margin_min" in err and "robust_stability_margin" in err


def test_a_missing_mu_metric_says_why():
    rep = {"gamma": 0.9, "robustness_status": "error", "robustness_reason": "mu analysis raised AssertionError: x"}
    with pytest.raises(DesignError, match="mu analysis raised AssertionError"):
        check.compare(rep, [Requirement("mu_upper_peak", 1.0, "max")], None)
