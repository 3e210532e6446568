"""Recorded walks from files: CITR and Vicon recordings and a plain CSV, validated.

Every loader returns ``list[Trajectory]``, one per agent track (or piece of one, see gaps),
with its times shifted to start at 0 and ``source`` the file it came from. Positions are the
ground-plane x, y in m of the file's own frame; nothing is rotated, scaled or cropped.

Formats
-------
CITR CSV (``*_traj_ped_filtered.csv``), header ``id,frame,label,x_est,y_est,vx_est,vy_est``:
    one row per pedestrian and video frame; ``t = frame / 29.97`` s; position ``x_est,
    y_est`` (m, Kalman-filtered); agent id = ``id``. ``label`` and velocities are not read.
Vicon derived CSV (``*_vicon_hat.csv``), header ``stamp_s,t_s,x_m,y_m,z_m,qx,qy,qz,qw``:
    one row per message; time = ``stamp_s`` (ROS header stamp, UNIX s); position ``x_m, y_m``;
    agent id = the file stem. The other columns are not read.
Vicon ROS1 bag (``*.bag``): the messages of one topic (default ``/vicon/hat/hat``,
    ``geometry_msgs/TransformStamped``; ``PoseStamped`` is read too); time = header stamp;
    position = translation (or pose position) x, y; agent id = the file stem.
Plain CSV, header exactly ``agent_id,t_s,x_m,y_m`` in any order (an unknown column is an
    error): one row per sample, any number of agents, rows of different agents may interleave.

Format detection (:func:`load_trajectories`): ``.bag`` by suffix; otherwise by the header:
a CSV is CITR if its header has a CITR-only column (``id``, ``frame``, ``x_est`` ...), Vicon
if it has a Vicon-only one (``stamp_s``, ``qx`` ...), plain if it has ``agent_id`` (or, with
none of these, ``t_s``/``x_m``/``y_m``); the format is then checked column by column. In a
folder (searched recursively, files in sorted path order) only ``.bag`` and ``.csv`` files
are candidates and those of no known format are skipped; a folder with none is an error.
A Vicon walk is loaded once: a derived CSV ``<walk>_vicon_<body>.csv`` is skipped when
``<walk>.bag`` lies in its folder or a folder above it (the bag is the original recording).

Validation (every failure is a :class:`DataError` of one line naming the file, the row - the
1-based line in the file, header = line 1, or message number in a bag - or the agent, the
field and what was expected). In order:

1. the file exists and has a supported format; the format's columns are all there (the
   missing ones are named); the file has data rows (blank lines are ignored);
2. every value read is a number, and a finite one (no NaN, no inf);
3. within an agent, in file order, time increases strictly. Two exceptions: in Vicon
   recordings (bag and derived CSV) a sample less than 5 ms after the previous kept one is
   a receive-time burst and is dropped; in the plain CSV a row repeating the previous time
   *and* position of its agent is dropped, the same time with a different position is an
   error;
4. rate: the median sample interval of each agent is at most 1 s (a walk, not waypoints);
5. gaps: an interval longer than ``max_gap_s`` splits a track; the pieces are agents
   ``"<id>"``, ``"<id>#2"``, ``"<id>#3"`` ..., each shifted to start at 0;
6. resampling (``rate_hz``): linear interpolation onto ``k / rate_hz`` from the first sample
   (:meth:`Trajectory.resampled`); the last sample is kept only on the grid;
7. a trajectory left with fewer than 2 samples (or too short for one interval at
   ``rate_hz``) is dropped if the file has others, else it is an error;
8. units: the 99th percentile of the speeds of all the file's trajectories, resampled to
   10 Hz whatever ``rate_hz`` is (so receive-time jitter does not create spikes), must be at
   most 5 m/s - a walking person stays below 3 m/s; more means the file is not in m and s.
"""

from __future__ import annotations

import functools
import math
import re
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from humans.errors import DataError
from humans.trajectory import FloatArray, Trajectory

__all__ = [
    "CITR_FPS",
    "VICON_TOPIC",
    "default_data_path",
    "load_citr_csv",
    "load_plain_csv",
    "load_trajectories",
    "load_vicon_bag",
    "load_vicon_csv",
]

CITR_FPS = 29.97
VICON_TOPIC = "/vicon/hat/hat"
VICON_BURST_S = 0.005
MAX_MEDIAN_INTERVAL_S = 1.0
MAX_P99_SPEED_M_S = 5.0
UNIT_CHECK_RATE_HZ = 10.0

IntArray = NDArray[np.int64]


@dataclass(frozen=True)
class _Format:
    """A CSV format: its header, the columns read, the columns only it has."""

    name: str
    columns: tuple[str, ...]
    agent: str | None
    time: str
    x: str
    y: str
    marks: frozenset[str]
    time_scale_s: float = 1.0
    rule: str = "strict"  # "strict", "burst" (Vicon) or "duplicates" (plain)
    closed: bool = False  # an unknown column is an error

    @property
    def required(self) -> tuple[str, ...]:
        return tuple(c for c in (self.agent, self.time, self.x, self.y) if c)


_CITR_COLUMNS = ("id", "frame", "label", "x_est", "y_est", "vx_est", "vy_est")
_VICON_COLUMNS = ("stamp_s", "t_s", "x_m", "y_m", "z_m", "qx", "qy", "qz", "qw")
CITR = _Format("CITR", _CITR_COLUMNS, "id", "frame", "x_est", "y_est", frozenset(_CITR_COLUMNS),
               time_scale_s=1.0 / CITR_FPS)
VICON_CSV = _Format("Vicon", _VICON_COLUMNS, None, "stamp_s", "x_m", "y_m",
                    frozenset({"stamp_s", "z_m", "qx", "qy", "qz", "qw"}), rule="burst")
PLAIN = _Format("plain", ("agent_id", "t_s", "x_m", "y_m"), "agent_id", "t_s", "x_m", "y_m",
                frozenset({"agent_id"}), rule="duplicates", closed=True)
CSV_FORMATS = (CITR, VICON_CSV, PLAIN)


@dataclass(frozen=True)
class _Track:
    """One agent's samples as read: time in the file's unit, rows for messages."""

    agent_id: str
    time: FloatArray
    xy_m: FloatArray
    rows: IntArray


@dataclass(frozen=True)
class _Raw:
    """What a reader found in one file, and how to name its parts in messages."""

    source: str
    tracks: list[_Track]
    time_field: str
    position_field: str
    time_scale_s: float = 1.0
    rule: str = "strict"
    row_word: str = "row"


# ----------------------------------------------------------------------------- public API


def load_citr_csv(path: str | Path, max_gap_s: float = 1.0) -> list[Trajectory]:
    """The pedestrians of one CITR ``*_traj_ped_filtered.csv``, as recorded (29.97 fps)."""
    return _finish(_read_csv(Path(path), CITR), None, max_gap_s)


def load_vicon_csv(path: str | Path, max_gap_s: float = 1.0) -> list[Trajectory]:
    """The one walk of a derived Vicon CSV (``stamp_s,t_s,x_m,y_m,...``), bursts dropped."""
    return _finish(_read_csv(Path(path), VICON_CSV), None, max_gap_s)


def load_vicon_bag(path: str | Path, topic: str = VICON_TOPIC,
                   max_gap_s: float = 1.0) -> list[Trajectory]:
    """The walk on ``topic`` of a ROS1 bag (header stamp, translation x, y), bursts dropped."""
    return _finish(_read_bag(Path(path), topic), None, max_gap_s)


def load_plain_csv(path: str | Path, max_gap_s: float = 1.0) -> list[Trajectory]:
    """All agents of a plain ``agent_id,t_s,x_m,y_m`` CSV, in order of first appearance."""
    return _finish(_read_csv(Path(path), PLAIN), None, max_gap_s)


def load_trajectories(path: str | Path, rate_hz: float | None = 10.0,
                      max_gap_s: float = 1.0) -> list[Trajectory]:
    """Every walk in a file or a folder (recursive, sorted), resampled to ``rate_hz``.

    ``rate_hz=None`` keeps the samples as recorded. Files are read in sorted path order and
    the trajectories of a file in order of first appearance, so the result is deterministic.
    """
    _check_arguments(rate_hz, max_gap_s)
    path = Path(path)
    if path.is_dir():
        files = _folder_files(path)
        return [t for file, reader in files for t in _finish(reader(file), rate_hz, max_gap_s)]
    reader = _reader_for(path)
    if reader is None:
        raise DataError(f"{path}: not a supported format: expected a .bag or a CSV with the "
                        f"header of {_expected_headers()}")
    return _finish(reader(path), rate_hz, max_gap_s)


def default_data_path() -> Path:
    """The project's recorded walks, ``data/humans`` next to the package."""
    path = Path(__file__).resolve().parents[1] / "data" / "humans"
    if not path.is_dir():
        raise DataError(f"{path}: data folder not found; expected the project's recorded walks "
                        "(data/humans with citr_p2p/ and crazyflie_human_vicon/)")
    return path


# ----------------------------------------------------------------------------- detection


def _check_arguments(rate_hz: float | None, max_gap_s: float) -> None:
    if rate_hz is not None and not (math.isfinite(rate_hz) and rate_hz > 0.0):
        raise DataError(f"rate_hz: expected a number > 0 in Hz or None, got {rate_hz!r}")
    if not (math.isfinite(max_gap_s) and max_gap_s > 0.0):
        raise DataError(f"max_gap_s: expected a number > 0 in s, got {max_gap_s!r}")


def _expected_headers() -> str:
    return "; ".join(f"{','.join(f.columns)} ({f.name})" for f in CSV_FORMATS)


def _header(path: Path) -> list[str] | None:
    """The column names of the first line, or None if it is not text; errors if missing."""
    try:
        with path.open("r", encoding="utf-8-sig", newline="") as file:
            line = file.readline(65536)
    except FileNotFoundError:
        raise DataError(f"{path}: file not found") from None
    except IsADirectoryError:
        raise DataError(f"{path}: expected a file, got a folder") from None
    except UnicodeDecodeError:
        return None
    except OSError as err:
        raise DataError(f"{path}: cannot read ({err.strerror})") from None
    if not line.strip():
        return [] if line == "" else None
    return [name.strip().strip('"').strip() for name in line.rstrip("\r\n").split(",")]


def _csv_format(header: list[str]) -> _Format | None:
    """The format whose own columns the header has most of (None: none, or a tie)."""
    names = set(header)
    hits = [(len(names & f.marks), f) for f in CSV_FORMATS]
    best = max(count for count, _ in hits)
    if best == 0:
        return PLAIN if names & set(PLAIN.required) else None
    winners = [f for count, f in hits if count == best]
    return winners[0] if len(winners) == 1 else None


Reader = Callable[[Path], _Raw]


def _reader_for(path: Path) -> Reader | None:
    """How to read a file (None: no known format). A missing or empty file is an error."""
    if path.suffix.lower() == ".bag":
        if not path.is_file():
            _header(path)  # raises the right message
        return functools.partial(_read_bag, topic=VICON_TOPIC)
    header = _header(path)
    if header == []:
        raise DataError(f"{path}: empty file: expected a header line and data rows")
    fmt = _csv_format(header) if header else None
    return None if fmt is None else functools.partial(_read_csv, fmt=fmt)


def _folder_files(root: Path) -> list[tuple[Path, Reader]]:
    """The readable files below ``root``, sorted, each Vicon walk once (bag over CSV)."""
    found: list[tuple[Path, Reader]] = []
    for file in sorted(p for p in root.rglob("*") if p.is_file()):
        hidden = any(part.startswith(".") for part in file.relative_to(root).parts)
        if hidden or file.suffix.lower() not in (".bag", ".csv") or file.stat().st_size == 0:
            continue
        reader = _reader_for(file)
        if reader is not None and not _has_bag(file, reader, root):
            found.append((file, reader))
    if not found:
        raise DataError(f"{root}: no trajectory files in the folder: expected .bag files or "
                        f"CSVs with the header of {_expected_headers()}")
    return found


def _has_bag(file: Path, reader: Reader, root: Path) -> bool:
    """Whether ``file`` is a derived Vicon CSV whose bag is in its folder or one above."""
    if not (isinstance(reader, functools.partial) and reader.keywords.get("fmt") is VICON_CSV):
        return False
    walk = re.sub(r"_vicon_[^_]+$", "", file.stem)
    folders = [file.parent, *file.parent.parents]
    return any((folder / f"{walk}.bag").is_file()
               for folder in folders[:len(file.parent.relative_to(root).parts) + 1])


# ----------------------------------------------------------------------------- CSV reading


def _read_csv(path: Path, fmt: _Format) -> _Raw:
    header = _header(path)
    if header is None:
        raise DataError(f"{path}: not a supported format: expected UTF-8 CSV text with the "
                        f"header {','.join(fmt.columns)} ({fmt.name})")
    if not header:
        raise DataError(f"{path}: empty file: expected the header {','.join(fmt.columns)} "
                        "and data rows")
    _check_columns(path, header, fmt)
    frame = _read_frame(path)
    blank = (frame.apply(lambda column: column.str.strip()) == "").all(axis=1)
    rows = frame.index.to_numpy()[~blank.to_numpy()] + 2
    frame = frame[~blank.to_numpy()]
    if frame.empty:
        raise DataError(f"{path}: empty file: no data rows after the header (line 1)")
    time, x, y = _numbers(path, frame, (fmt.time, fmt.x, fmt.y), rows)
    agents = (frame[fmt.agent].str.strip().to_numpy(dtype=str) if fmt.agent
              else np.full(len(frame), path.stem))
    if fmt.agent and (agents == "").any():
        row = int(rows[np.flatnonzero(agents == "")[0]])
        raise DataError(f"{path}: row {row}: {fmt.agent}: expected an agent id, got an "
                        "empty field")
    tracks = _group(agents, time, np.stack([x, y], axis=1), rows)
    return _Raw(str(path), tracks, fmt.time, f"{fmt.x}, {fmt.y}", fmt.time_scale_s, fmt.rule)


def _check_columns(path: Path, header: list[str], fmt: _Format) -> None:
    doubled = sorted({name for name in header if header.count(name) > 1})
    if doubled:
        raise DataError(f"{path}: row 1 (header): {doubled[0]}: expected each column once, "
                        "it appears twice")
    missing = [name for name in fmt.required if name not in header]
    if missing:
        raise DataError(f"{path}: row 1 (header): missing column{'s' * (len(missing) > 1)} "
                        f"{', '.join(missing)}: expected {','.join(fmt.columns)} ({fmt.name})")
    unknown = [name for name in header if name not in fmt.columns]
    if fmt.closed and unknown:
        raise DataError(f"{path}: row 1 (header): {unknown[0]}: unknown column, expected "
                        f"exactly {','.join(fmt.columns)} in any order ({fmt.name})")


def _read_frame(path: Path) -> pd.DataFrame:
    """Every cell as text; row i of the frame is line i + 2 of the file."""
    try:
        frame = pd.read_csv(path, dtype=str, keep_default_na=False, skip_blank_lines=False,
                            skipinitialspace=True, encoding="utf-8-sig")
    except pd.errors.ParserError as err:
        match = re.search(r"Expected (\d+) fields in line (\d+), saw (\d+)", str(err))
        if match is None:
            raise DataError(f"{path}: not a readable CSV ({err})") from None
        expected, line, saw = match.groups()
        raise DataError(f"{path}: row {line}: expected {expected} fields as in the header, "
                        f"got {saw}") from None
    except UnicodeDecodeError:
        raise DataError(f"{path}: not a supported format: expected UTF-8 CSV text") from None
    frame.columns = [str(c).strip().strip('"').strip() for c in frame.columns]
    return frame


def _numbers(path: Path, frame: pd.DataFrame, columns: tuple[str, ...],
             rows: IntArray) -> list[FloatArray]:
    """The columns as floats; the earliest non-number or non-finite value is an error."""
    values, problems = [], []
    for column in columns:
        text = frame[column].str.strip()
        number = pd.to_numeric(text, errors="coerce").to_numpy(dtype=float)
        said_nan = text.str.lower().isin(("nan", "+nan", "-nan")).to_numpy()
        bad = ~np.isfinite(number)
        if bad.any():
            k = int(np.flatnonzero(bad)[0])
            problems.append((k, column, text.iloc[k], bool(np.isnan(number[k]) and
                                                           not said_nan[k])))
        values.append(number)
    if problems:
        k, column, value, not_number = min(problems, key=lambda p: p[0])
        got = "an empty field" if value == "" else repr(value)
        what = "a number" if not_number else "a finite number (no NaN or inf)"
        raise DataError(f"{path}: row {rows[k]}: {column}: expected {what}, got {got}")
    return values


def _group(agents: NDArray[Any], time: FloatArray, xy: FloatArray,
           rows: IntArray) -> list[_Track]:
    """One track per agent, in order of first appearance, samples in file order."""
    codes, names = pd.factorize(agents)
    order = np.argsort(codes, kind="stable")
    bounds = np.cumsum(np.bincount(codes, minlength=len(names)))[:-1]
    return [_Track(str(name), time[index], xy[index], rows[index])
            for name, index in zip(names, np.split(order, bounds), strict=True)]


# ----------------------------------------------------------------------------- bag reading


@functools.lru_cache(maxsize=1)
def _typestore() -> Any:
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS1_NOETIC)


def _read_bag(path: Path, topic: str) -> _Raw:
    from rosbags.rosbag1 import Reader as BagReader
    from rosbags.rosbag1 import ReaderError

    if not path.is_file():
        _header(path)  # file not found / a folder
    try:
        with BagReader(path) as bag:
            connections = [c for c in bag.connections if c.topic == topic]
            if not connections:
                topics = ", ".join(sorted({c.topic for c in bag.connections}))
                raise DataError(f"{path}: topic {topic}: not in the bag, expected one of "
                                f"{topics}")
            samples = [_bag_sample(path, topic, c.msgtype, raw)
                       for c, _, raw in bag.messages(connections=connections)]
    except ReaderError as err:
        raise DataError(f"{path}: not a supported format: expected a readable ROS1 bag "
                        f"({err})") from None
    if not samples:
        raise DataError(f"{path}: topic {topic}: empty, expected messages")
    return _bag_raw(path, topic, samples)


def _bag_sample(path: Path, topic: str, msgtype: str, raw: bytes) -> tuple[int, float, float]:
    """(header stamp in ns, x, y) of one message."""
    message = _typestore().deserialize_ros1(raw, msgtype)
    if hasattr(message, "transform"):
        point = message.transform.translation
    elif hasattr(message, "pose"):
        point = message.pose.position
    else:
        raise DataError(f"{path}: topic {topic}: expected geometry_msgs/TransformStamped or "
                        f"PoseStamped messages, got {msgtype}")
    stamp = message.header.stamp
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec), float(point.x), float(point.y)


def _bag_raw(path: Path, topic: str, samples: list[tuple[int, float, float]]) -> _Raw:
    stamps = np.array([s[0] for s in samples], dtype=np.int64)
    xy = np.array([(s[1], s[2]) for s in samples], dtype=float)
    rows = np.arange(1, len(samples) + 1)
    bad = ~np.isfinite(xy).all(axis=1)
    if bad.any():
        k = int(np.flatnonzero(bad)[0])
        raise DataError(f"{path}: message {rows[k]} on {topic}: transform.translation: "
                        f"expected finite x, y (no NaN or inf), got {xy[k].tolist()}")
    time = (stamps - stamps[0]) * 1e-9
    track = _Track(path.stem, time, xy, rows)
    return _Raw(str(path), [track], f"{topic} header.stamp", f"{topic} translation x, y",
                1.0, "burst", "message")


# ----------------------------------------------------------------------------- validation


def _finish(raw: _Raw, rate_hz: float | None, max_gap_s: float) -> list[Trajectory]:
    """Order, rate, gaps, resampling, short tracks and units: the rules of the docstring."""
    _check_arguments(rate_hz, max_gap_s)
    pieces: list[tuple[str, FloatArray, FloatArray]] = []
    for track in raw.tracks:
        time_s, xy = _ordered(raw, track)
        _check_rate(raw, track.agent_id, time_s)
        pieces.extend(_split(track.agent_id, time_s, xy, max_gap_s))
    kept = [t for piece in pieces if (t := _trajectory(raw, *piece, rate_hz)) is not None]
    if not kept:
        agent, time_s, _ = pieces[0]
        span = f", spanning at least {1.0 / rate_hz:g} s at {rate_hz:g} Hz" if rate_hz else ""
        raise DataError(f"{raw.source}: agent {agent}: {raw.time_field}: expected at least 2 "
                        f"samples{span}, got {len(time_s)} over {time_s[-1]:g} s, and the "
                        "file has no other trajectory")
    _check_units(raw, kept, rate_hz)
    return kept


def _where(raw: _Raw, track: _Track, k: int) -> str:
    return f"{raw.source}: {raw.row_word} {track.rows[k]} (agent {track.agent_id})"


def _ordered(raw: _Raw, track: _Track) -> tuple[FloatArray, FloatArray]:
    """Times (s) and positions with the format's order rule applied (drops or errors)."""
    if raw.rule == "burst":
        keep = _burst_free(raw, track)
    else:
        dt = np.diff(track.time)
        same = (dt == 0.0) & (np.diff(track.xy_m, axis=0) == 0.0).all(axis=1)
        duplicate = same if raw.rule == "duplicates" else np.zeros_like(same)
        keep = np.concatenate([[True], ~duplicate])
        bad = np.flatnonzero((dt <= 0.0) & ~duplicate)
        if len(bad):
            _order_error(raw, track, int(bad[0]) + 1, int(bad[0]))
    return track.time[keep] * raw.time_scale_s, track.xy_m[keep]


def _burst_free(raw: _Raw, track: _Track) -> NDArray[np.bool_]:
    """Drop samples less than 5 ms after the last kept one; time running back is an error."""
    keep = np.ones(len(track.time), dtype=bool)
    last = 0
    for k in range(1, len(track.time)):
        dt_s = (track.time[k] - track.time[last]) * raw.time_scale_s
        if dt_s < 0.0:
            _order_error(raw, track, k, last)
        if dt_s < VICON_BURST_S:
            keep[k] = False
        else:
            last = k
    return keep


def _order_error(raw: _Raw, track: _Track, k: int, previous: int) -> None:
    now, before = track.time[k], track.time[previous]
    if raw.rule == "duplicates" and now == before:
        raise DataError(f"{_where(raw, track, k)}: {raw.time_field}: duplicate time {now:g} "
                        f"with a different position than {raw.row_word} "
                        f"{track.rows[previous]}, expected one position per time")
    raise DataError(f"{_where(raw, track, k)}: {raw.time_field}: expected time increasing "
                    f"within an agent, got {now:g} after {before:g} ({raw.row_word} "
                    f"{track.rows[previous]})")


def _check_rate(raw: _Raw, agent: str, time_s: FloatArray) -> None:
    if len(time_s) < 2:
        return
    median_s = float(np.median(np.diff(time_s)))
    if median_s > MAX_MEDIAN_INTERVAL_S:
        raise DataError(f"{raw.source}: agent {agent}: {raw.time_field}: expected a median "
                        f"sample interval of at most {MAX_MEDIAN_INTERVAL_S:g} s (a recorded "
                        f"walk, not waypoints), got {median_s:g} s")


def _split(agent: str, time_s: FloatArray, xy: FloatArray,
           max_gap_s: float) -> list[tuple[str, FloatArray, FloatArray]]:
    """Pieces between gaps longer than ``max_gap_s``: ``id``, ``id#2`` ..., from t = 0."""
    cuts = np.flatnonzero(np.diff(time_s) > max_gap_s) + 1
    pieces = zip(np.split(time_s, cuts), np.split(xy, cuts), strict=True)
    return [(agent if i == 0 else f"{agent}#{i + 1}", t - t[0], p)
            for i, (t, p) in enumerate(pieces)]


def _trajectory(raw: _Raw, agent: str, time_s: FloatArray, xy: FloatArray,
                rate_hz: float | None) -> Trajectory | None:
    """The piece as a Trajectory (resampled), or None if it is too short for one."""
    if len(time_s) < 2:
        return None
    trajectory = Trajectory(agent, time_s, xy, raw.source)
    return _resampled(trajectory, rate_hz) if rate_hz else trajectory


def _resampled(trajectory: Trajectory, rate_hz: float) -> Trajectory | None:
    if trajectory.duration_s * rate_hz + 1e-9 < 1.0:
        return None
    return trajectory.resampled(rate_hz)


def _at_check_rate(trajectory: Trajectory) -> Trajectory:
    resampled = _resampled(trajectory, UNIT_CHECK_RATE_HZ)
    return trajectory if resampled is None else resampled


def _check_units(raw: _Raw, trajectories: list[Trajectory], rate_hz: float | None) -> None:
    """Reject the file if the 99th-percentile speed at 10 Hz is not a walking person's."""
    checked = [t if rate_hz == UNIT_CHECK_RATE_HZ else _at_check_rate(t) for t in trajectories]
    p99 = float(np.percentile(np.concatenate([t.speeds_m_s for t in checked]), 99))
    if p99 > MAX_P99_SPEED_M_S:
        fastest = max(checked, key=lambda t: float(np.percentile(t.speeds_m_s, 99)))
        raise DataError(f"{raw.source}: agent {fastest.agent_id} (fastest): "
                        f"{raw.position_field}: expected metres and seconds: 99th-percentile "
                        f"speed {p99:.2f} m/s, a walking person stays below 3 m/s")
