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

from flightstack.model.attitude import rot_x, rot_y, rot_z

T_NED_ENU = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
"""v_ned = T_NED_ENU @ v_enu (its own inverse)."""
T_FRD_FLU = np.diag([1.0, -1.0, -1.0])
"""v_frd = T_FRD_FLU @ v_flu (its own inverse)."""


_SWAP_XY = np.array([1, 0, 2], dtype=np.intp)
_FLIP_Z = np.array([1.0, 1.0, -1.0])
_FLIP_YZ = np.array([1.0, -1.0, -1.0])
for _constant in (_SWAP_XY, _FLIP_Z, _FLIP_YZ):
    _constant.flags.writeable = False
_HALF_SQRT2 = math.sqrt(0.5)


def enu_to_ned(v: np.ndarray) -> np.ndarray:
    """World vector ENU -> NED; works on (3,) or (N, 3)."""
    return np.asarray(v, dtype=float).take(_SWAP_XY, axis=-1) * _FLIP_Z


def flu_to_frd(v: np.ndarray) -> np.ndarray:
    """Body vector FLU -> FRD; works on (3,) or (N, 3)."""
    return np.asarray(v, dtype=float) * _FLIP_YZ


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
    """Quaternion (w, x, y, z) of body FLU -> world ENU, as body FRD -> world NED (unit, w >= 0).

    Both T are half turns: T_NED_ENU about (1, 1, 0)/sqrt 2, q_a = (0, s, s, 0), and
    T_FLU_FRD about x, q_b = (0, 1, 0, 0), with s = 1/sqrt 2. Multiplied out,
    q_a (w, x, y, z) q_b = -s (w + z, x + y, x - y, w - z): a closed form of
    ``quat_from_rotation(rotation_enu_flu_to_ned_frd(rotation_from_quat(q)))`` (the
    tests check the two agree). The map is its own inverse."""
    w, x, y, z = np.asarray(q_enu_flu, dtype=float).tolist()  # scalar arithmetic: a tenth of numpy's time on 4
    norm = math.sqrt(w * w + x * x + y * y + z * z)  # as np.linalg.norm sums them
    w, x, y, z = w / norm, x / norm, y / norm, z / norm
    sign = -_HALF_SQRT2 if w + z < 0 else _HALF_SQRT2
    return np.array([(w + z) * sign, (x + y) * sign, (x - y) * sign, (w - z) * sign])


quat_ned_frd_to_enu_flu = quat_enu_flu_to_ned_frd
"""Quaternion of body FRD -> world NED, as body FLU -> world ENU (the same half turns)."""


def mavlink_rpy_from_rotation(R_enu_flu: np.ndarray) -> tuple[float, float, float]:
    """(roll, pitch, yaw) [rad] as MAVLink ATTITUDE carries them, from R_world_body (ENU <- FLU).

    Z-Y-X angles of R_ned_frd = Rz(yaw) Ry(pitch) Rx(roll): yaw = atan2(R10, R00),
    pitch = -asin(R20), roll = atan2(R21, R22). Yaw lies in (-pi, pi].
    """
    return zyx_angles(rotation_enu_flu_to_ned_frd(R_enu_flu))


def zyx_angles(R_ned_frd: np.ndarray) -> tuple[float, float, float]:
    """(roll, pitch, yaw) [rad] of R_ned_frd = Rz(yaw) Ry(pitch) Rx(roll), yaw in (-pi, pi]."""
    pitch = -math.asin(max(-1.0, min(1.0, R_ned_frd[2, 0])))
    roll = math.atan2(R_ned_frd[2, 1], R_ned_frd[2, 2])
    yaw = math.atan2(R_ned_frd[1, 0], R_ned_frd[0, 0])
    return roll, pitch, yaw


def rotation_from_mavlink_rpy(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """R_world_body (ENU <- FLU) from MAVLink ATTITUDE roll, pitch, yaw [rad]."""
    return rotation_ned_frd_to_enu_flu(rot_z(yaw) @ rot_y(pitch) @ rot_x(roll))
