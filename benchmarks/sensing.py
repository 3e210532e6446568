"""Performance of the floor-camera sensing chain, measured on demand (not a test).

Prints a table and one JSON object: median wall time of rendering one 64 x 64 floor image
(camera over an edge, over the floor, over the belt; with motion blur), of belt-edge detection
in one image (Canny + Hough + sub-pixel fit), of one estimator update from an image, and of the
optic flow of one frame pair (phase correlation + refinement).

    .venv/bin/python benchmarks/sensing.py [--repeats N]
"""

from __future__ import annotations

import math
import time

import numpy as np
from timing import median_s, parse_repeats, report

from hrc.world.floor_camera import FloorCamera, FloorCameraConfig
from navstack.geometry import Pose2D, Twist2D
from navstack.sensing.belt_edge import BeltEdgeEstimator, detect_edge_lines, expected_image_angle
from navstack.sensing.optic_flow import image_shift_px
from navstack.surface import Belt, SpeedSchedule, Surface


def main() -> None:
    repeats = parse_repeats(__doc__.splitlines()[0], 500)
    belt = Belt(Pose2D(0.0, 0.0, 0.25), 1.2, SpeedSchedule.constant(0.0789))
    start = time.perf_counter()
    camera = FloorCamera(FloorCameraConfig(), Surface((belt,)), np.random.default_rng(0))
    setup_s = time.perf_counter() - start
    blurred = FloorCamera(FloorCameraConfig(exposure_s=0.01), Surface((belt,)),
                          np.random.default_rng(0))
    over = {name: Pose2D(*belt.frame_w.transform([0.3, y_b]), 0.7)
            for name, y_b in (("edge", 0.03), ("floor", -0.4), ("belt", 0.6))}
    edge_image = camera.render(over["edge"], 1.0)
    angle = expected_image_angle(belt.direction_w, over["edge"], camera.camera)
    estimator = BeltEdgeEstimator(belt)
    prev, nxt = camera.render(over["belt"], 1.0), camera.render(over["belt"], 1.0 + 1.0 / 6.0)
    result = {"camera_setup_ms": 1000 * setup_s}
    for name, pose in over.items():
        result[f"render_{name}_ms"] = 1000 * median_s(lambda p=pose: camera.render(p, 1.0),
                                                       repeats)
    result["render_motion_blur_ms"] = 1000 * median_s(
        lambda: blurred.render(over["edge"], 1.0, Twist2D(0.3, 0.0, 0.0)), repeats)
    result["edge_detection_ms"] = 1000 * median_s(
        lambda: detect_edge_lines(edge_image, angle, math.radians(10.0)), repeats)
    result["edge_detection_no_edge_ms"] = 1000 * median_s(
        lambda: detect_edge_lines(prev, angle, math.radians(10.0)), repeats)
    result["estimator_observe_ms"] = 1000 * median_s(
        lambda: estimator.observe(edge_image, camera.camera, over["edge"]), repeats)
    result["optic_flow_pair_ms"] = 1000 * median_s(lambda: image_shift_px(prev, nxt),
                                                    repeats)
    result["optic_flow_pair_peak_only_ms"] = 1000 * median_s(
        lambda: image_shift_px(prev, nxt, refine_iterations=0), repeats)
    report(result)


if __name__ == "__main__":
    main()
