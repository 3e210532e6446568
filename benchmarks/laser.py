"""Performance of the laser chain, measured on demand (not a test).

Prints a table and one JSON object: median wall time of one simulated S300 sweep (541 beams)
in a workstation of 100 segments (walls, cars, robots, racks as rectangles) and 3 circles
(people), of the noise-free ray casting alone, of both scanners' sweeps, and of the line and
corner extraction from one sweep, and of the EKF: one prediction, one line update and one
corner update on the default workstation layout (static features and cars); plus the number
of features found.

    .venv/bin/python benchmarks/laser.py [--repeats N]
"""

from __future__ import annotations

import numpy as np
from timing import median_s, parse_repeats, report

from hrc.layout import default_layout_path, load_layout
from hrc.world.laser import (
    LaserScannerSim,
    polygon_segments,
    rectangle_segments,
    robot_footprint_segments,
)
from navstack.features import FeatureConfig, extract_features
from navstack.geometry import Pose2D, Twist2D
from navstack.localization import BeltEkf, EkfConfig
from navstack.sensing.laser import LaserConfig


def workstation(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """100 segments and 3 circles in W around a robot at the origin."""
    parts = [polygon_segments([[-12.0, -7.0], [12.0, -7.0], [12.0, 7.0], [-12.0, 7.0]])]
    parts += [rectangle_segments(Pose2D(x, 3.0, 0.0), 4.5, 1.8) for x in (-8.0, -2.5, 3.0, 8.5)]
    parts += [robot_footprint_segments(Pose2D(x, -2.5, th)) for x, th in ((-5.0, 0.3),
                                                                          (4.0, -1.2))]
    while len(parts) < 25:                      # racks and tables along the side walls
        x, y = rng.uniform(-11.0, 11.0), rng.choice([-6.0, 6.0]) + rng.uniform(-0.4, 0.4)
        parts.append(rectangle_segments(Pose2D(x, y, rng.uniform(-0.2, 0.2)),
                                        rng.uniform(0.6, 2.5), rng.uniform(0.4, 0.9)))
    people = np.array([[1.5, -1.2, 0.25], [-2.0, 1.0, 0.25], [6.0, -0.5, 0.25]])
    return np.concatenate(parts), people


def main() -> None:
    repeats = parse_repeats(__doc__.splitlines()[0], 300)
    segments, people = workstation(np.random.default_rng(0))
    config = LaserConfig()
    sim = LaserScannerSim(config, np.random.default_rng(1))
    pose = Pose2D(0.0, 0.0, 0.2)
    scan = sim.scan(0, pose, 0.0, segments, people)
    features = extract_features(scan, sim.mounts[0], FeatureConfig())
    result = {
        "segments": len(segments),
        "circles": len(people),
        "beams": config.beams,
        "scan_ms": 1000 * median_s(lambda: sim.scan(0, pose, 0.0, segments, people), repeats),
        "ray_cast_only_ms": 1000 * median_s(
            lambda: sim.true_ranges(0, pose, segments, people), repeats),
        "scan_both_scanners_ms": 1000 * median_s(
            lambda: sim.scan_all(pose, 0.0, segments, people), repeats),
        "features_ms": 1000 * median_s(
            lambda: extract_features(scan, sim.mounts[0], FeatureConfig()), repeats),
        "lines": len(features.lines),
        "corners": len(features.corners),
        **ekf_timings(repeats),
    }
    report(result)


def ekf_timings(repeats: int) -> dict[str, float]:
    """One EKF prediction and one update of each kind, seen from Start of the workstation."""
    layout = load_layout(default_layout_path())
    ekf = BeltEkf(layout.static_map(), layout.start_w, 0.0, EkfConfig())
    sim = LaserScannerSim(LaserConfig(range_noise_m=0.01), np.random.default_rng(2))
    found = extract_features(sim.scan(0, layout.start_w, 0.0, layout.obstacle_segments_w(0.0)),
                             sim.mounts[0], FeatureConfig())
    line, corner = found.lines[0], found.corners[0]
    return {
        "ekf_predict_ms": 1000 * median_s(
            lambda: ekf.predict(0.01, Twist2D(0.1, 0.0, 0.0), 0.0789, 0.001), repeats),
        "ekf_line_update_ms": 1000 * median_s(
            lambda: ekf.update_line(line.alpha_rad, line.rho_m, line.cov, line.endpoints_r),
            repeats),
        "ekf_corner_update_ms": 1000 * median_s(
            lambda: ekf.update_corner(corner.point_r, corner.cov), repeats),
    }


if __name__ == "__main__":
    main()
