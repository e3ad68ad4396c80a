"""Bad input: one line naming the field, exit 2, no traceback."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap

import pytest

from quadadapt.cli import main

BAD = {
    "unknown_key": ("controller:\n  alpah: 3\n", "controller.alpah: unknown key; did you mean 'alpha'?"),
    "unknown_section": ("controler: {}\n", "controler: unknown key; did you mean 'controller'?"),
    "wrong_type": ("controller:\n  alpha: fast\n", "controller.alpha: expected a number, got str 'fast'"),
    "negative_mass": ("vehicle:\n  perturbation:\n    mass_kg: -0.5\n", "vehicle.perturbation.mass_kg: must be > 0, got -0.5"),
    "triangle": (
        "vehicle:\n  perturbation:\n    inertia_kg_m2: [0.003, 0.003, 0.0129]\n",
        "vehicle.perturbation.inertia_kg_m2: breaks the triangle inequality Ix + Iy >= Iz",
    ),
    "bad_choice": ("rotors:\n  mode: idael\n", "rotors.mode: must be one of ['ideal', 'limited'], got 'idael' (did you mean 'ideal'?)"),
    "unstable_alpha": ("controller:\n  alpha: 10000\n", "controller.alpha: α·Δt·Î/I"),
    "period": ("simulation:\n  timestep_s: 0.0003\n", "simulation.control_rate_hz: the control period"),
    "wrong_vector": ("controller:\n  kp: [1, 2]\n", "controller.kp: expected a number or a list of 3 numbers"),
    "not_mapping": ("- 1\n- 2\n", "expected a mapping"),
    "yaml_syntax": ("controller: {alpha: [1, 2\n", "not valid YAML"),
    "unused_key": ("trajectory:\n  type: hover\n  radius_m: 2\n", "trajectory.radius_m: not used by type 'hover'"),
    "unused_rotor_key": ("rotors:\n  mode: ideal\n  tau_m_s: 0.02\n", "rotors.tau_m_s: not used by mode 'ideal'"),
    "unused_yaw_key": ("trajectory:\n  yaw: {type: rate, amplitude_rad: 1}\n", "trajectory.yaw.amplitude_rad: not used by type 'rate'"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_input_is_one_line_and_exit_2(case, tmp_path, capsys):
    text, expected = BAD[case]
    path = tmp_path / f"{case}.yaml"
    path.write_text(text)
    for command in (["validate", str(path)], ["run", str(path), "--out", str(tmp_path / "out")]):
        assert main(command) == 2
        err = capsys.readouterr().err.strip()
        assert err.count("\n") == 0, err
        assert err.startswith(f"error: {path}: ")
        assert expected in err
    assert not (tmp_path / "out").exists()


def test_missing_file(tmp_path, capsys):
    assert main(["run", str(tmp_path / "nope.yaml")]) == 2
    err = capsys.readouterr().err.strip()
    assert err == f"error: {tmp_path / 'nope.yaml'}: no such scenario file"


def test_real_process_exit_code_and_no_traceback(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text(textwrap.dedent("vehicle:\n  perturbation:\n    mass_kg: -1\n"))
    proc = subprocess.run([sys.executable, "-m", "quadadapt", "run", str(path)], capture_output=True, text=True)
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    assert proc.stderr.strip().endswith("vehicle.perturbation.mass_kg: must be > 0, got -1.0")


def test_validate_accepts_shipped_scenarios(capsys):
    from pathlib import Path

    paths = sorted(str(p) for p in (Path(__file__).resolve().parent.parent / "scenarios").glob("*.yaml"))
    assert main(["validate", *paths]) == 0
    assert capsys.readouterr().out.count("ok: ") == len(paths)


def test_failed_expectations_exit_1(tmp_path, capsys):
    path = tmp_path / "strict.yaml"
    path.write_text(
        "trajectory: {type: hover}\nsimulation: {duration_s: 0.2}\nlogging: {rerun: false}\n"
        "expect:\n  inertia_error_pct: {max: 0.001}\n"
        "vehicle:\n  perturbation: {inertia_scale: [1.3, 1.3, 1.3]}\n"
    )
    assert main(["run", str(path), "--out", str(tmp_path / "run")]) == 1
    assert "FAILED expectation" in capsys.readouterr().out


def test_baselines_fly_when_a_shadow_steers_the_adaptive_flight(tmp_path, capsys):
    """--baselines freezes the controller section's law; with controller.estimator naming a
    shadow, the baselines must still fly (the shadow stays a shadow there)."""
    path = tmp_path / "bl.yaml"
    path.write_text("name: bl\nsimulation: {duration_s: 0.2}\nlogging: {rerun: false}\n"
                    "estimators: [{type: rls, name: ls}]\ncontroller: {estimator: ls}\n")
    code = main(["run", str(path), "--out", str(tmp_path / "bl"), "--baselines"])
    assert code in (0, 1), capsys.readouterr().err
    for variant in ("fixed-nominal", "fixed-true"):
        summary = json.loads((tmp_path / f"bl-{variant}" / "summary.json").read_text())
        assert summary["variant"] == variant and summary["control_estimator"] == "paper"
        assert "ls" in summary["estimators"]


# Found by a fuzz pass of the command line: silent defaults, ignored flags, misleading or
# internal messages. Each is one line on stderr and exit 2 now, before anything runs.
_FLY = "name: tiny\nsimulation: {duration_s: 0.02}\nlogging: {rate_hz: 100, rerun: false}\n"


@pytest.mark.parametrize("argv, says", [
    (["run", "{s}", "--out", ""], "--out: must not be empty"),
    (["run", "{s}", "--keep-serving", "--out", "{t}/ks"], "--keep-serving: only with --serve"),
    (["run", "identfy"], "did you mean the shipped scenario 'identify'?"),
    (["run", "{t}/sweep.yaml"], "looks like a sweep file; fly it with quadadapt sweep"),
    (["sweep", "{s}"], "looks like a scenario file; fly it with quadadapt run"),
    (["sweep", "small", "--full-logs", "abc"], "expected comma-separated flight indices"),
    (["sweep", "nosuch"], "nor a shipped sweep name"),
    (["benchmark", "--quick", "--estimators", ""], "--estimators: must not be empty"),
    (["bench", "identify", "--flights", "3"], "--flights: only with --sweep"),
    (["bench", "identify", "--sweep-threads", "2"], "--sweep-threads: only with --sweep"),
    (["run", "{s}", "--out", "{t}/a\nb"], "must not hold control characters"),
])
def test_empty_ignored_or_mixed_up_arguments_are_one_line(tmp_path, capsys, argv, says):
    scenario = tmp_path / "s.yaml"
    scenario.write_text(_FLY)
    (tmp_path / "sweep.yaml").write_text(f"name: sw\nbase: {scenario}\ngrid: {{seed: [1, 2]}}\n")
    try:
        code = main([a.replace("{s}", str(scenario)).replace("{t}", str(tmp_path)) for a in argv])
    except SystemExit as exc:  # argparse's own errors: one line and exit 2 (cli._Parser)
        code = exc.code
    err = capsys.readouterr().err
    assert code == 2 and says in err and err.count("\n") == 1, err
    assert not (tmp_path / "ks").exists() and not any(p.name.startswith("a") for p in tmp_path.iterdir())


def test_export_of_a_run_stopped_at_t0_is_a_header_only_table(tmp_path, capsys):
    """A run interrupted as it starts keeps a log of 0 samples: export writes its columns and no
    rows (it used to be a traceback from reshaping an empty array)."""
    import numpy as np

    scenario = tmp_path / "s.yaml"
    scenario.write_text(_FLY)
    run = tmp_path / "run"
    assert main(["run", str(scenario), "--out", str(run)]) in (0, 1)
    log = dict(np.load(run / "flight.npz"))
    np.savez_compressed(run / "flight.npz", **{k: v[:0] for k, v in log.items()})
    capsys.readouterr()
    assert main(["export", str(run), "--out", str(tmp_path / "t.csv")]) == 0
    lines = (tmp_path / "t.csv").read_text().splitlines()
    assert len(lines) == 1 and lines[0].startswith("t_s,pos_m_x")


@pytest.mark.parametrize("text, says", [
    ("simulation: {duration_s: 010}\n", "'010' has a leading zero, which YAML 1.1 reads as an octal number"),
    ("simulation: {control_rate_hz: 01750}\n", "leading zero"),
    ("simulation: {duration_s: 1:30}\n", "'1:30' is a base-60 number in YAML 1.1"),
    ("simulation: {duration_s: 0.0005}\n", "shorter than one control period (0.001 s): nothing would fly"),
    ("simulation: {duration_s: 0.000001}\n", "nothing would fly"),
])
def test_a_number_yaml_would_change_or_a_flight_of_nothing_is_refused(tmp_path, capsys, text, says):
    """Found by the fuzz pass: `duration_s: 010` flew 8 s (YAML 1.1 octal), `1:30` 90 s (base 60),
    and a duration under one control period flew nothing and passed its expectations."""
    path = tmp_path / "s.yaml"
    path.write_text("name: n\n" + text)
    assert main(["validate", str(path)]) == 2
    err = capsys.readouterr().err
    assert says in err and err.count("\n") == 1, err


def test_a_duration_that_is_not_whole_periods_is_said(tmp_path, capsys):
    path = tmp_path / "s.yaml"
    path.write_text("name: n\nsimulation: {duration_s: 0.0125}\nlogging: {rate_hz: 100, rerun: false}\n")
    main(["run", str(path), "--out", str(tmp_path / "r")])
    assert "the flight ends at 0.012 s" in capsys.readouterr().err


def test_a_suites_misspelt_estimator_type_is_named_not_its_control_role(tmp_path, capsys):
    suite = tmp_path / "suite.yaml"
    suite.write_text("name: t\npaths: {hover: {trajectory: {type: hover}}}\nconditions: {ideal: {}}\n"
                     "seeds: {count: 1}\nestimators: [{type: rsl}]\ncontrol_role: [rls]\n")
    assert main(["benchmark", str(suite), "--out", str(tmp_path / "b")]) == 2
    err = capsys.readouterr().err
    assert "estimators[0].type" in err and "did you mean 'rls'?" in err and "control_role" not in err, err


_MY_EST = '''
from quadadapt.estimators.base import Estimator


class Fixed(Estimator):
    """Answers the inertia it was reset with."""
    def reset(self, w1_0, inertia_0_kg_m2):
        self._w1, self._i = tuple(w1_0), tuple(inertia_0_kg_m2)
    def update(self, sig, dt_s):
        pass
    @property
    def w1(self):
        return self._w1
    @property
    def inertia_kg_m2(self):
        return self._i
'''


def test_a_custom_estimators_file_is_found_beside_its_scenario(tmp_path, monkeypatch, capsys):
    """class_path: my est.py:Fixed is taken from the scenario file's folder (it used to fly only
    from that folder as the working one), and a folder with a colon in its name is a path."""
    for folder in (tmp_path / "proj", tmp_path / "c:olon"):
        folder.mkdir()
        (folder / "my est.py").write_text(_MY_EST)
        path = folder / "s.yaml"
        cp = "my est.py:Fixed" if folder.name == "proj" else f"{folder / 'my est.py'}:Fixed"
        path.write_text(_FLY + f"estimators: [{{type: custom, name: mine, class_path: '{cp}'}}]\n")
        elsewhere = tmp_path / "elsewhere"
        elsewhere.mkdir(exist_ok=True)
        monkeypatch.chdir(elsewhere)
        assert main(["run", str(path), "--out", str(tmp_path / f"run-{folder.name.replace(':', '')}")]) == 0, capsys.readouterr().err


def test_an_estimate_no_rigid_body_has_is_said(tmp_path, capsys):
    """A user's estimator ending with a moment <= 0 (or the triangle inequality broken) still
    ends its flight, but the summary says so (it used to pass without a word)."""
    (tmp_path / "neg.py").write_text(_MY_EST.replace("return self._i", "return (-1.0, 2e-3, 3e-3)"))
    path = tmp_path / "s.yaml"
    path.write_text(_FLY + "estimators: [{type: custom, name: mine, class_path: 'neg.py:Fixed'}]\n")
    main(["run", str(path), "--out", str(tmp_path / "run")])
    out = capsys.readouterr().out
    assert "estimator mine (shadow) ends with an inertia that no rigid body has: a moment <= 0" in out
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["estimators"]["mine"]["not_physical"].startswith("a moment <= 0")
    assert "not_physical" not in summary["estimators"]["paper"]  # the control role's law, physical
