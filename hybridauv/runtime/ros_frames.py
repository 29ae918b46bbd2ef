"""NED/FRD (inside hybridauv) <-> ENU/FLU (ROS REP-103/105, Foxglove's 3D view), at the boundary.

Inside, the earth frame is NED (x north, y east, z down) and the body frame FRD (x
forward, y starboard, z down), attitude as ZYX Euler angles (phi, theta, psi). ROS
(REP-103) and Foxglove's 3D panel use ENU (x east, y north, z up) and FLU (x forward,
y left, z up), attitude as a unit quaternion (x, y, z, w) of the body frame in the earth
frame. With T the NED->ENU axis swap and F the FRD->FLU flip (both their own inverse):

    p_enu = T p_ned,   R_enu_flu = T R_ned_frd F,   v_flu = F v_frd,   w_flu = F w_frd.

:func:`ned_frd_to_enu_flu` and :func:`enu_flu_to_ned_frd` are the only place this is done.
"""

from __future__ import annotations

import numpy as np

from ..core.frames import rotation

__all__ = ["WORLD_FRAME", "BODY_FRAME", "NED_TO_ENU", "FRD_TO_FLU", "matrix_to_quaternion",
           "quaternion_to_matrix", "ned_frd_to_enu_flu", "enu_flu_to_ned_frd"]

#: REP-105 frame names: the earth-fixed frame (ENU) and the vehicle's body frame (FLU).
WORLD_FRAME, BODY_FRAME = "map", "base_link"
#: NED -> ENU (x <-> y, z flipped); its own inverse.
NED_TO_ENU = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
#: FRD -> FLU (y and z flipped); its own inverse.
FRD_TO_FLU = np.diag([1.0, -1.0, -1.0])


def matrix_to_quaternion(R: np.ndarray) -> np.ndarray:
    """Unit quaternion (x, y, z, w), w >= 0, of a rotation matrix (Shepperd's method)."""
    tr = R[0, 0] + R[1, 1] + R[2, 2]
    if tr > 0:
        s = 2.0 * np.sqrt(1.0 + tr)
        q = np.array([(R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s, 0.25 * s])
    else:
        i = int(np.argmax(np.diag(R)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * np.sqrt(1.0 + R[i, i] - R[j, j] - R[k, k])
        q = np.zeros(4)
        q[i] = 0.25 * s
        q[j] = (R[j, i] + R[i, j]) / s
        q[k] = (R[k, i] + R[i, k]) / s
        q[3] = (R[k, j] - R[j, k]) / s
    q /= np.linalg.norm(q)
    return -q if q[3] < 0 else q


def quaternion_to_matrix(q) -> np.ndarray:
    """Rotation matrix of a quaternion (x, y, z, w) (normalised first)."""
    x, y, z, w = np.asarray(q, dtype=float) / np.linalg.norm(q)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def ned_frd_to_enu_flu(eta, nu):
    """(position m ENU (3,), quaternion (x, y, z, w) of FLU in ENU, linear velocity m/s FLU (3,),
    angular velocity rad/s FLU (3,)) of a pose ``eta`` = [x, y, z, phi, theta, psi] (NED, rad)
    and body velocity ``nu`` = [u, v, w, p, q, r] (FRD)."""
    eta = np.asarray(eta, dtype=float)
    nu = np.asarray(nu, dtype=float)
    R = NED_TO_ENU @ rotation(eta) @ FRD_TO_FLU
    return NED_TO_ENU @ eta[:3], matrix_to_quaternion(R), FRD_TO_FLU @ nu[:3], FRD_TO_FLU @ nu[3:6]


def enu_flu_to_ned_frd(position, quaternion, linear, angular):
    """The inverse of :func:`ned_frd_to_enu_flu`: (eta (6,), nu (6,)), Euler angles with
    theta in [-pi/2, pi/2] and phi, psi in (-pi, pi]."""
    R = NED_TO_ENU @ quaternion_to_matrix(quaternion) @ FRD_TO_FLU
    theta = -np.arcsin(np.clip(R[2, 0], -1.0, 1.0))
    phi = np.arctan2(R[2, 1], R[2, 2])
    psi = np.arctan2(R[1, 0], R[0, 0])
    eta = np.concatenate([NED_TO_ENU @ np.asarray(position, dtype=float), [phi, theta, psi]])
    nu = np.concatenate([FRD_TO_FLU @ np.asarray(linear, dtype=float), FRD_TO_FLU @ np.asarray(angular, dtype=float)])
    return eta, nu
