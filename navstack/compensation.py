"""Algorithm 1 of Unhelkar et al. (IEEE RAM 2018): compensate each wheel for the moving floor.

The nominal controller turns a body twist into wheel velocities (Eq. 1) as if the floor were
still. On a belt the floor under wheel i moves with v_surf(p_i); for the wheel's contact point
to move with the commanded velocity v_i in W, it must roll relative to the floor at::

    v_i,cmd^R = v_i^R - R(theta)^T v_surf^W(p_i)

(wheels on the static floor are unchanged). Subtracting per wheel, not per body, is what lets a
robot straddle a belt edge: two wheels roll with the belt, two do not.

Two refinements over the paper's listing, both off when set to zero:

* ``contact_patch_length_m``: a tyre touches the floor along a short patch, so the floor
  velocity under it changes gradually as the patch crosses an edge; we subtract the mean
  surface velocity over the patch, not the value at its centre.
* ``lookahead_s``: steering and drive need time to reach a new set-point (the steering loop's
  ramp lag, the drive's time constant). Evaluating the surface at where the contact point will
  be ``lookahead_s`` later makes the wheel arrive at the belt velocity when the patch does.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from navstack.config import StrictConfig, param
from navstack.geometry import FloatArray, Pose2D
from navstack.surface import Surface


@dataclass(frozen=True)
class CompensationConfig(StrictConfig):
    enabled: bool = param(True, doc="Algorithm 1 on; off = the nominal architecture")
    lookahead_s: float = param(0.04, ge=0.0, le=1.0, unit="s",
                               doc="evaluate the surface where each contact point will be then")
    contact_patch_length_m: float = param(0.03, ge=0.0, le=0.2, unit="m",
                                          doc="tyre contact patch length along the wheel")


def surface_velocity_at_wheels_r(surface: Surface, pose_w: Pose2D, wheel_xy_m: ArrayLike,
                                 wheel_velocities_r: ArrayLike, steer_rad: ArrayLike,
                                 t_s: float, config: CompensationConfig) -> FloatArray:
    """Surface velocity (m/s, in R) under each wheel's contact patch, ``lookahead_s`` ahead.

    Per-wheel floats (lists are taken as they are): four wheels, where numpy's per-call cost
    would exceed the arithmetic."""
    lookahead, theta = config.lookahead_s, pose_w.theta
    c, s = math.cos(theta), math.sin(theta)
    centers_w, patch_dirs_w = [], []
    for (x, y), (vx, vy), steer in zip(_floats(wheel_xy_m), _floats(wheel_velocities_r),
                                       _floats(steer_rad), strict=True):
        ax, ay = x + vx * lookahead, y + vy * lookahead
        centers_w.append((pose_w.x + c * ax - s * ay, pose_w.y + s * ax + c * ay))
        patch_dirs_w.append((math.cos(steer + theta), math.sin(steer + theta)))
    v_surf_w = surface.mean_velocities_along(centers_w, patch_dirs_w,
                                             config.contact_patch_length_m,
                                             t_s + lookahead)
    return np.array([(c * vx + s * vy, c * vy - s * vx) for vx, vy in v_surf_w]
                    ).reshape(-1, 2)


def _floats(values: ArrayLike) -> list:
    """Values as (nested) lists of floats; lists pass as they are."""
    return values if isinstance(values, list) else np.asarray(values, dtype=float).tolist()


def compensate(wheel_velocities_r: FloatArray, v_surf_r: FloatArray) -> FloatArray:
    """Algorithm 1, per wheel: the velocity to roll at relative to the floor under it."""
    return np.asarray(wheel_velocities_r) - np.asarray(v_surf_r)
