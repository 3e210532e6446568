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

The per-wheel loop is a compiled kernel (:func:`wheel_surface_velocities_r`) on the surface's
belts as arrays (``Surface.belt_arrays``), with the surface laws of :mod:`navstack.surface`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit
from numpy.typing import ArrayLike

from navstack.config import StrictConfig, param
from navstack.geometry import FloatArray, Pose2D
from navstack.surface import Surface, belt_velocities, segment_velocity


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
    """Surface velocity (m/s, in R) under each wheel's contact patch, ``lookahead_s`` ahead
    (:func:`wheel_surface_velocities_r` on the surface's belt arrays)."""
    xy = np.asarray(wheel_xy_m, dtype=float).reshape(-1, 2)
    wheels = len(xy)
    velocities = np.asarray(wheel_velocities_r, dtype=float).reshape(wheels, 2)
    steer = np.broadcast_to(np.asarray(steer_rad, dtype=float), (wheels,))
    strips, knots = surface.belt_arrays
    return wheel_surface_velocities_r(pose_w.x, pose_w.y, pose_w.theta, xy, velocities, steer,
                                      t_s, config.lookahead_s, config.contact_patch_length_m,
                                      strips, knots)


@njit(cache=True)
def wheel_surface_velocities_r(x_w: float, y_w: float, theta: float, wheel_xy_m: FloatArray,
                               wheel_velocities_r: FloatArray, steer_rad: FloatArray,
                               t_s: float, lookahead_s: float, patch_length_m: float,
                               strips: FloatArray, knots: FloatArray) -> FloatArray:
    """The surface velocity in R under each wheel (N, 2), on ``Surface.belt_arrays``.

    Wheel i at r_i moving with v_i (both in R) has its contact point at
    ``a_i = r_i + v_i lookahead`` then, at ``p + R(theta) a_i`` in W; its patch lies along the
    wheel, at heading ``psi_i + theta`` in W. The mean floor velocity over the patch
    (:func:`navstack.surface.segment_velocity` at ``t + lookahead``) is rotated into R by
    R(theta)^T.
    """
    floor_w = belt_velocities(strips, knots, t_s + lookahead_s)
    c, s = math.cos(theta), math.sin(theta)
    v_surf_r = np.empty((wheel_xy_m.shape[0], 2))
    for i in range(wheel_xy_m.shape[0]):
        ax = wheel_xy_m[i, 0] + wheel_velocities_r[i, 0] * lookahead_s
        ay = wheel_xy_m[i, 1] + wheel_velocities_r[i, 1] * lookahead_s
        heading = steer_rad[i] + theta
        vx, vy = segment_velocity(strips, floor_w, x_w + c * ax - s * ay, y_w + s * ax + c * ay,
                                  math.cos(heading), math.sin(heading), patch_length_m)
        v_surf_r[i, 0] = c * vx + s * vy
        v_surf_r[i, 1] = c * vy - s * vx
    return v_surf_r


@njit(cache=True)
def compensate(wheel_velocities_r: FloatArray, v_surf_r: FloatArray) -> FloatArray:
    """Algorithm 1, per wheel: the velocity to roll at relative to the floor under it."""
    return wheel_velocities_r - v_surf_r
