"""Tyre-floor contact: force from the slip between the wheel and the floor under it.

pymunk is 2-D and sees the floor from above, so floor friction is not a pymunk contact. For
each wheel we compute the slip velocity at its contact patch (in W, m/s)::

    s_i = v_body(p_i) - (v_floor(p_i) + v_roll,i)

where v_body(p_i) = v + omega x (p_i - c) is the chassis velocity at the steering axis,
v_floor the mean surface velocity over the contact patch (the belt moves under the wheels; a
patch on an edge sees part of each side) and v_roll = R(theta) r_w theta_dot (cos psi, sin psi)
the wheel's own rolling velocity. The horizontal contact force is linear in slip and
saturates at the friction limit (a regularised Coulomb law)::

    F_i = -C s_i                  if |C s_i| <= mu N_i
        = -mu N_i s_i / |s_i|     otherwise

|F_i| is what loads the wheel's drive and steering motors: the paper's "torque at the wheels".
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from navstack.config import StrictConfig, param
from navstack.geometry import FloatArray


@dataclass(frozen=True)
class TyreConfig(StrictConfig):
    # 40x the default: a 120 kg base would need 0.3 ms substeps (WorldConfig.validate)
    slip_stiffness_n_s_m: float = param(2500.0, gt=0.0, le=1e5, unit="N/(m/s)",
                                        doc="force per slip velocity in the linear region")
    friction_coefficient: float = param(0.8, gt=0.0, le=2.0, doc="tyre-floor friction")
    contact_patch_length_m: float = param(0.03, ge=0.0, le=0.2, unit="m")


def tyre_forces(slip_w: FloatArray, normal_load_n: FloatArray, config: TyreConfig) -> FloatArray:
    """Horizontal contact force (N, in W) on the chassis at each wheel, shape (N, 2)."""
    slip = np.asarray(slip_w, dtype=float).reshape(-1, 2).tolist()
    loads = np.broadcast_to(np.asarray(normal_load_n, dtype=float), (len(slip),)).tolist()
    return np.array([tyre_force(sx, sy, load, config) for (sx, sy), load
                     in zip(slip, loads, strict=True)]).reshape(-1, 2)


def tyre_force(slip_x: float, slip_y: float, normal_load_n: float,
               config: TyreConfig) -> tuple[float, float]:
    """The force law above for one wheel in plain floats: (F_x, F_y)."""
    return saturated_force(slip_x, slip_y, config.slip_stiffness_n_s_m,
                           config.friction_coefficient * normal_load_n)


@njit(cache=True)
def saturated_force(slip_x: float, slip_y: float, stiffness_n_s_m: float,
                    limit_n: float) -> tuple[float, float]:
    """The force law above for one wheel, given C and the friction limit mu N: (F_x, F_y).
    A compiled kernel: the world's substep kernel calls it for every tyre."""
    fx = -stiffness_n_s_m * slip_x
    fy = -stiffness_n_s_m * slip_y
    magnitude = math.sqrt(fx * fx + fy * fy)
    if magnitude > limit_n:
        scale = limit_n / max(magnitude, 1e-12)
        return fx * scale, fy * scale
    return fx, fy
