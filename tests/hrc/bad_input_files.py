"""The malformed and awkward files the bad-input cases (test_bad_input.py) name."""

from __future__ import annotations

from pathlib import Path

from hrc.layout import default_layout_path
from hrc.workspace import default_workspace_path


def write_bad_files(folder: Path) -> None:
    """Write, in ``folder``: a file and a folder where outputs go, a layout with coincident
    human goals, one with a UTF-8 byte-order mark, two walks (too few to split), configs with
    an unknown key, a control rate that does not divide the world's step rate, a mass beyond
    the models and inverted stop durations, an output folder in which a result file's
    name is taken by a folder, and a workspace with a delivery off its rail."""
    (folder / "afile").write_text("not a folder\n")
    (folder / "adir").mkdir()
    (folder / "outdir_with_folder" / "factory.json").mkdir(parents=True)
    layout = default_layout_path().read_text(encoding="utf-8")
    (folder / "bom.toml").write_bytes(b"\xef\xbb\xbf" + layout.encode())
    (folder / "coincident.toml").write_text(_second_goal_onto_first(layout))
    (folder / "unknown_key.toml").write_text("no_such_key = 1\n")
    (folder / "rate_70.toml").write_text("control_rate_hz = 70.0\n")
    (folder / "heavy.toml").write_text("[world]\nrobot_mass_kg = 600.0\n")
    (folder / "inverted_stops.toml").write_text("stop_min_s = 30.0\nstop_max_s = 10.0\n")
    rows = ["agent_id,t_s,x_m,y_m"] + [f"{agent},{k / 10:.1f},{0.13 * k:.3f},{2.0 * agent:.1f}"
                                       for agent in range(2) for k in range(40)]
    (folder / "two_walks.csv").write_text("\n".join(rows) + "\n")
    workspace = default_workspace_path().read_text(encoding="utf-8")
    (folder / "off_rail.toml").write_text(workspace.replace(
        'name = "D3"\nframe = "W"\nx_m = 0.0\ny_m = -1.8',
        'name = "D3"\nframe = "W"\nx_m = 0.0\ny_m = -2.6'))


def _second_goal_onto_first(layout: str) -> str:
    """The layout with its second [[human_goals]] moved onto the first."""
    head, *goals = layout.split("[[human_goals]]")
    first = dict(line.split("=", 1) for line in goals[0].splitlines()
                 if line.startswith(("x_m", "y_m")))
    moved = "\n".join(f"{line.split('=')[0]}={first[line.split('=')[0]]}"
                      if line.startswith(("x_m", "y_m")) else line
                      for line in goals[1].splitlines())
    return "[[human_goals]]".join([head, goals[0], moved + "\n", *goals[2:]])
