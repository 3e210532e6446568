"""Bad input, as a new user would type it, across every command: one error line on stderr
(after any progress lines), exit code 2, a word that names what was wrong, no traceback and no
result written.

One row per case: the arguments, and a fragment the message must contain. A seeded fuzz pass
then throws out-of-range and malformed values at every numeric option the parser has.
"""

from __future__ import annotations

import argparse
import math

import numpy as np
import pytest

from hrc.cli import build_parser, main
from tests.hrc.bad_input_files import write_bad_files

CASES = [
    # output locations: checked before any work
    ("experiment summary --out afile", "expected a folder, found a file"),
    ("factory --out afile", "expected a folder, found a file"),
    ("factory --out afile/below", "Not a directory"),
    ("factory sweep --out afile", "expected a folder, found a file"),
    ("humans playback --out afile", "expected a folder, found a file"),
    ("predict evaluate --out afile", "expected a folder, found a file"),
    ("predict evaluate --out /proc/no/such", "cannot write there"),
    ("factory --out outdir_with_folder", "factory.json: expected a file, found a folder"),
    ("experiment hold --plot fig.txt", "expected a name ending in .png, .pdf, .svg"),
    ("experiment hold --plot fig", "no extension"),
    ("experiment hold --plot adir", "--plot: output file adir: expected a file"),
    ("experiment crossing --plot afile/fig.png", "--plot: output folder afile"),
    ("experiment sensing --plot /proc/no/fig.png", "cannot write there"),
    # numbers that pass a > 0 check but cannot run
    ("experiment crossing --speed 1e-6", "--speed"),
    ("experiment crossing --speed 0", ">= 0.01"),
    ("experiment hold --duration 1e-9", "--duration"),
    ("experiment hold --duration 0", ">= 1"),
    ("experiment crossing --seed -1", "--seed"),
    ("experiment hold --seed -1", "--seed"),
    ("experiment sensing --seed -1", "--seed"),
    ("experiment localization --seed -1", "--seed"),
    ("experiment sensing --seed 1.5", "whole number"),
    ("factory --seed 9223372036854775808", "0..9223372036854775807"),
    ("predict evaluate --seed -1", "--seed"),
    ("humans playback --seed -1", "--seed"),
    ("factory --belt-stop 5:0", "the stop's duration"),
    ("factory --belt-stop -1:5", "the stop's time"),
    ("factory --belt-stop 5:3601", "<= 3600"),
    ("factory --belt-stop 10:5 --belt-stop 12:5", "--belt-stop 12:5"),
    ("factory --iterations 2 --belt-stop 3500:5", "horizon"),
    ("factory --iterations 0", "1..500"),
    ("factory sweep --workers 0", "1..64"),
    ("factory sweep --seeds 5-2", "--seeds"),
    ("humans playback --trials 0", "1..10000"),
    ("experiment sensing --outage-at 1e9", "<= 3600"),
    ("experiment crossing --belt-stop-at 1e9", "<= 3600"),
    ("experiment crossing --belt-speed nan", "finite"),
    ("experiment crossing --belt-speed inf", "finite"),
    ("experiment crossing --heading-deg 1e400", "finite"),
    ("experiment hold --overlap 1.5", "<= 1"),
    ("experiment crossing --approach-deg 5", ">= 10"),
    # messages that misled
    ("experiment sensing --map-error-m -0.6", ">= -0.5"),
    ("experiment sensing --map-error-m=-0.6", ">= -0.5"),
    ("factory --belt-stop 3", "AT_S:FOR_S"),
    ("factory --belt-stop 3:", "AT_S:FOR_S"),
    ("experiment crossing --belt-stop-at 5 --belt-restart-at 5.1", "--belt-restart-at"),
    ("experiment crossing --belt-restart-at 8", "--belt-stop-at as well"),
    ("experiment localization --layout coincident.toml", "coincides with 'rack'"),
    ("humans playback --layout coincident.toml", "human_goals[1]"),
    ("predict evaluate --data two_walks.csv", "expected at least 3 recorded walks"),
    ("predict evaluate --horizons 1,1,1", "distinct"),
    ("predict evaluate --horizons 0", "> 0"),
    ("predict evaluate --horizons 11", "<= 10"),
    ("predict evaluate --horizons 1.25", "--horizons: horizons_s: 1.25 s is not a whole number"),
    ("predict evaluate --horizons ,", "like 1,2,3,5"),
    ("predict evaluate --predictor nope", "--predictor"),
    # files that are missing or malformed
    ("experiment hold --config missing.toml", "missing.toml: file not found"),
    ("config show --config adir", "got a directory"),
    ("config show --config unknown_key.toml", "unknown key 'no_such_key'"),
    ("factory --factory-config missing.toml", "file not found"),
    ("experiment hold --config rate_70.toml", "whole divisor of the world's step rate"),
    ("config show --config rate_70.toml", "nearest valid: 100 Hz"),
    ("experiment crossing --config heavy.toml", "world.robot_mass_kg"),
    ("factory --factory-config inverted_stops.toml", "stop_min_s: expected <= stop_max_s"),
    ("factory sweep --factory-config inverted_stops.toml", "inverted_stops.toml"),
    ("humans playback --data missing_walks", "missing_walks"),
    ("experiment localization --layout missing.toml", "file not found"),
    # the shared-workspace trial
    ("trial --robot linear --workspace off_rail.toml",
     "robot_goals[2]: goal 'D3' at (0, -2.6) m is 0.8 m off the rail"),
    ("trial --workspace missing.toml", "missing.toml: file not found"),
    ("trial --predictor nope", "--predictor: expected one of"),
    ("trial --animate fig.png", "--animate: output file fig.png: expected a name ending in .gif"),
    ("trial --out afile", "expected a folder, found a file"),
    ("trial --seed -1", "--seed"),
    ("trial --robot wheeled", "invalid choice"),
]


@pytest.fixture
def bad_files(tmp_path, monkeypatch):
    """A working folder with the files the cases name; the cases run in it."""
    write_bad_files(tmp_path)
    monkeypatch.chdir(tmp_path)
    return tmp_path


def run(argv: list[str]) -> int:
    try:
        return main(argv)
    except SystemExit as exit_:      # argparse's errors
        return int(exit_.code or 0)


@pytest.mark.parametrize("command, fragment", CASES, ids=[c for c, _ in CASES])
def test_bad_input_is_one_line_and_exit_code_2(command, fragment, bad_files, capsys):
    before = sorted(p.relative_to(bad_files) for p in bad_files.rglob("*"))
    code = run(command.split())
    captured = capsys.readouterr()
    errors = [line for line in captured.err.splitlines() if line.startswith("hrc")]
    assert code == 2, captured.err
    assert len(errors) == 1 and fragment in errors[0], captured.err
    assert "Traceback" not in captured.err and captured.out == ""
    after = sorted(p.relative_to(bad_files) for p in bad_files.rglob("*"))
    assert [p for p in after if p not in before and p.suffix in (".json", ".csv")] == []


def test_a_layout_with_a_byte_order_mark_loads(bad_files):
    from hrc.layout import load_layout

    assert load_layout(bad_files / "bom.toml").human_goals[0].name == "rack"


# --------------------------------------------------------------------------- fuzz


def numeric_options() -> list[tuple[str, argparse.Action]]:
    """(command, option) for every option of every command whose value is a bounded number."""
    found = []

    def walk(parser: argparse.ArgumentParser, prefix: str) -> None:
        for action in parser._actions:
            if isinstance(action, argparse._SubParsersAction):
                for name, sub in action.choices.items():
                    walk(sub, f"{prefix} {name}".strip())
            elif hasattr(action.type, "bounds"):
                found.append((prefix, action))

    walk(build_parser(), "")
    return found


def test_every_numeric_option_has_both_bounds():
    options = numeric_options()
    assert len(options) >= 30
    unbounded = [(c, a.option_strings[0]) for c, a in options
                 if a.type.bounds[0] is None or a.type.bounds[1] is None]
    assert unbounded == []


def bad_values(low: float, high: float, rng: np.random.Generator) -> list[str]:
    """Values no bounded numeric option may accept: outside [low, high], or not a number."""
    span = max(1.0, high - low)
    return [repr(low - span * rng.uniform(0.001, 3)), repr(high + span * rng.uniform(0.001, 3)),
            f"{-rng.uniform(1, 9):.3g}e{rng.integers(3, 300)}", "nan", "-inf", "1e999",
            str(rng.choice(["", "abc", "1,5", "0x10", "1/2", "½", "1 m"]))]


@pytest.mark.parametrize("seed", range(3))
def test_fuzz_every_numeric_option_rejects_out_of_range_values(seed, capsys):
    rng = np.random.default_rng(seed)
    parser = build_parser()
    for command, action in numeric_options():
        low, high, low_open = action.type.bounds
        option = action.option_strings[0]
        values = bad_values(low, high, rng) + ([repr(float(low))] if low_open else [])
        for value in values:
            with pytest.raises(SystemExit) as exit_:
                parser.parse_args([*command.split(), f"{option}={value}"])
            err = capsys.readouterr().err
            assert exit_.value.code == 2 and err.count("\n") == 1 and option in err, \
                (command, option, value, err)


@pytest.mark.parametrize("seed", range(3))
def test_fuzz_every_numeric_option_reads_in_range_values(seed):
    """In range, negative values included, both `--x -1` and `--x=-1` give the number."""
    rng = np.random.default_rng(seed)
    parser = build_parser()
    for command, action in numeric_options():
        low, high, low_open = action.type.bounds
        if action.type.__qualname__.startswith("_count"):
            text = str(int(rng.integers(low, min(high, 10**6), endpoint=True)))
        else:
            text = f"{rng.uniform(low, high):.6e}"
            if low_open and float(text) <= low:
                text = f"{high:.6e}"
        for argv in ([*command.split(), action.option_strings[0], text],
                     [*command.split(), f"{action.option_strings[0]}={text}"]):
            parsed = getattr(parser.parse_args(argv), action.dest)
            got = parsed[-1] if isinstance(parsed, list) else parsed
            assert math.isclose(got, float(text)), (argv, got)
