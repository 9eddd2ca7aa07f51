"""Conversions between the inside frames (world ENU, body FLU) and MAVLink's (NED, FRD).

One function each way, all tested both ways (tests/model/test_frames.py). Each of
these maps is its own inverse, so the "back" name is the same function as the "there"
name:

* vectors: ENU (east, north, up) <-> NED (north, east, down): swap x and y, negate z;
  FLU (forward, left, up) <-> FRD (forward, right, down): negate y and z;
* attitude: ``R_ned_frd = T_NED_ENU @ R_enu_flu @ T_FLU_FRD``;
* MAVLink ``ATTITUDE`` roll, pitch, yaw: the aerospace Z-Y-X angles of ``R_ned_frd``
  (yaw from north towards east, pitch nose up, roll right wing down).
"""

from __future__ import annotations

import math

import numpy as np

from flightstack.model.attitude import quat_from_rotation, rot_x, rot_y, rot_z, rotation_from_quat

T_NED_ENU = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
"""v_ned = T_NED_ENU @ v_enu (its own inverse)."""
T_FRD_FLU = np.diag([1.0, -1.0, -1.0])
"""v_frd = T_FRD_FLU @ v_flu (its own inverse)."""


def enu_to_ned(v: np.ndarray) -> np.ndarray:
    """World vector ENU -> NED; works on (3,) or (N, 3)."""
    v = np.asarray(v, dtype=float)
    return np.stack([v[..., 1], v[..., 0], -v[..., 2]], axis=-1)


def flu_to_frd(v: np.ndarray) -> np.ndarray:
    """Body vector FLU -> FRD; works on (3,) or (N, 3)."""
    v = np.asarray(v, dtype=float)
    return np.stack([v[..., 0], -v[..., 1], -v[..., 2]], axis=-1)


def rotation_enu_flu_to_ned_frd(R_enu_flu: np.ndarray) -> np.ndarray:
    """R_ned_frd = T_NED_ENU R_enu_flu T_FRD_FLU (both T are their own inverses)."""
    return T_NED_ENU @ R_enu_flu @ T_FRD_FLU


ned_to_enu = enu_to_ned
"""World vector NED -> ENU (the same swap and sign flip)."""
frd_to_flu = flu_to_frd
"""Body vector FRD -> FLU (the same sign flips)."""
rotation_ned_frd_to_enu_flu = rotation_enu_flu_to_ned_frd
"""R_enu_flu = T_NED_ENU R_ned_frd T_FRD_FLU."""


def quat_enu_flu_to_ned_frd(q_enu_flu: np.ndarray) -> np.ndarray:
    """Quaternion (w, x, y, z) of body FLU -> world ENU, as body FRD -> world NED (w >= 0)."""
    return quat_from_rotation(rotation_enu_flu_to_ned_frd(rotation_from_quat(q_enu_flu)))


def quat_ned_frd_to_enu_flu(q_ned_frd: np.ndarray) -> np.ndarray:
    return quat_from_rotation(rotation_ned_frd_to_enu_flu(rotation_from_quat(q_ned_frd)))


def mavlink_rpy_from_rotation(R_enu_flu: np.ndarray) -> tuple[float, float, float]:
    """(roll, pitch, yaw) [rad] as MAVLink ATTITUDE carries them, from R_world_body (ENU <- FLU).

    Z-Y-X angles of R_ned_frd = Rz(yaw) Ry(pitch) Rx(roll): yaw = atan2(R10, R00),
    pitch = -asin(R20), roll = atan2(R21, R22). Yaw lies in (-pi, pi].
    """
    R = rotation_enu_flu_to_ned_frd(R_enu_flu)
    pitch = -math.asin(max(-1.0, min(1.0, R[2, 0])))
    roll = math.atan2(R[2, 1], R[2, 2])
    yaw = math.atan2(R[1, 0], R[0, 0])
    return roll, pitch, yaw


def rotation_from_mavlink_rpy(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """R_world_body (ENU <- FLU) from MAVLink ATTITUDE roll, pitch, yaw [rad]."""
    return rotation_ned_frd_to_enu_flu(rot_z(yaw) @ rot_y(pitch) @ rot_x(roll))
