"""The command line: one JSON object, figures, and one clear line with exit code 2 on bad input."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

from hrc.cli import main
from hrc.experiments.closed_loop import SimulationConfig
from navstack.config import load_toml

ROOT = Path(__file__).resolve().parents[2]
SHIPPED_CONFIG = ROOT / "data" / "robots" / "rob_at_work_3.toml"


def _hrc(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "hrc.cli", *args], capture_output=True,
                          text=True, cwd=ROOT, timeout=600)


def test_crossing_json_is_one_object_with_the_required_keys(tmp_path):
    plot = tmp_path / "crossing.png"
    result = _hrc("experiment", "crossing", "--json", "--plot", str(plot), "--belt-speed", "0.05")
    assert result.returncode == 0, result.stderr
    metrics = json.loads(result.stdout)
    for key in ("max_deviation_m", "mean_deviation_m", "final_deviation_m",
                "peak_wheel_force_n", "transition_peak_wheel_force_n", "crossed"):
        assert key in metrics
    assert metrics["max_deviation_m"] < 0.01
    assert plot.stat().st_size > 10_000


def test_hold_json_has_the_required_keys(tmp_path, capsys):
    plot = tmp_path / "hold.png"
    assert main(["experiment", "hold", "--duration", "5", "--json", "--plot", str(plot)]) == 0
    metrics = json.loads(capsys.readouterr().out)
    for key in ("mean_deviation_m", "max_deviation_m", "max_heading_error_rad",
                "peak_wheel_force_n", "mean_abs_drive_cmd_on_belt_rad_s",
                "mean_abs_drive_cmd_off_belt_rad_s"):
        assert key in metrics
    assert plot.exists()


@pytest.mark.parametrize("args, fragment", [
    (["experiment", "crossing", "--speed", "-0.3"], "--speed"),
    (["experiment", "crossing", "--belt-speed", "1.5"], "--belt-speed"),
    (["experiment", "crossing", "--belt-speed", "nan"], "--belt-speed"),
    (["experiment", "crossing", "--approach-deg", "0"], "--approach-deg"),
    (["experiment", "crossing", "--belt-restart-at", "3"], "--belt-restart-at"),
    (["experiment", "crossing", "--belt-stop-at", "5", "--belt-restart-at", "4"],
     "--belt-restart-at"),
    (["experiment", "hold", "--duration", "-1"], "--duration"),
    (["experiment", "hold", "--overlap", "1.2"], "--overlap"),
    (["experiment", "hold", "--overlap", "inf"], "--overlap"),
    (["experiment", "hold", "--config", "no/such/file.toml"], "no/such/file.toml"),
])
def test_bad_input_is_one_line_and_exit_code_2(args, fragment):
    result = _hrc(*args)
    assert result.returncode == 2
    assert result.stdout == ""
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert fragment in lines[0]
    assert "Traceback" not in result.stderr


def test_malformed_config_names_file_and_key(tmp_path):
    bad = tmp_path / "robot.toml"
    bad.write_text("[controller.compensation]\nlookahed_s = 0.1\n")
    result = _hrc("experiment", "hold", "--config", str(bad))
    assert result.returncode == 2
    assert str(bad) in result.stderr and "controller.compensation.lookahed_s" in result.stderr
    bad.write_text("[world]\ndt_s = 0.05\n")
    result = _hrc("experiment", "hold", "--config", str(bad))
    assert result.returncode == 2 and "world.dt_s" in result.stderr and "<= 0.02" in result.stderr


def test_shipped_robot_config_equals_the_built_in_defaults():
    assert load_toml(SimulationConfig, SHIPPED_CONFIG) == SimulationConfig()


def test_help_explains_units():
    result = _hrc("experiment", "crossing", "--help")
    assert result.returncode == 0
    assert "m/s" in result.stdout and "deg" in result.stdout


def test_config_show_reproduces_the_shipped_file_and_loads_back(tmp_path):
    result = _hrc("config", "show")
    assert result.returncode == 0, result.stderr
    assert result.stdout == SHIPPED_CONFIG.read_text()
    edited = tmp_path / "robot.toml"
    edited.write_text(result.stdout.replace("lookahead_s = 0.04", "lookahead_s = 0.02"))
    assert load_toml(SimulationConfig, edited).controller.compensation.lookahead_s == 0.02


@pytest.mark.parametrize("args, fragment", [
    (["experiment", "sensing", "--packet-loss", "1.0"], "--packet-loss"),
    (["experiment", "sensing", "--packet-loss", "-0.1"], "--packet-loss"),
    (["experiment", "sensing", "--outage-s", "-2"], "--outage-s"),
    (["experiment", "sensing", "--outage-s", "nan"], "--outage-s"),
    (["experiment", "sensing", "--map-error-m", "nan"], "--map-error-m"),
    (["experiment", "hold", "--sensing", "psychic"], "--sensing"),
])
def test_bad_sensing_input_is_one_line_and_exit_code_2(args, fragment):
    result = _hrc(*args)
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and fragment in lines[0] and "Traceback" not in result.stderr


def test_bad_layout_is_one_line_naming_file_and_key(tmp_path):
    from hrc.layout import default_layout_path

    bad = tmp_path / "layout.toml"
    bad.write_text(default_layout_path().read_text().replace("width_m", "width_cm", 1))
    result = _hrc("experiment", "localization", "--layout", str(bad))
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and str(bad) in lines[0] and "width_cm" in lines[0]
