"""The layouts of the plant state, the measurement and the reference, named once.

x = [eta (6), nu (6), actuator states (n_act)]: eta = NED position (m) and ZYX Euler angles
(rad), nu = body velocity (m/s, rad/s), then one state per actuator in the vehicle file's
order (rpm, N or rad). The measurement a controller sees is x[:N_MEAS] = [eta, nu], channel
by channel :data:`CHANNELS`. The reference is (u_d, psi_d, z_d) (:data:`REFERENCE_NAMES`).

The controlled DOFs are surge (X), heave (Z), pitch (M) and yaw (N) of the 6-DOF
generalised force (X, Y, Z, K, M, N): :data:`CONTROLLED_DOFS`, :data:`CONTROLLED_INDEX`.
"""

import numpy as np

__all__ = ["ETA_START", "NU_START", "N_POSE_VELOCITY", "N_MEAS", "ACTUATORS_START", "CHANNELS",
           "CHANNEL_UNITS", "REFERENCE_NAMES", "REFERENCE_UNITS", "N_REF", "DOF_LABELS", "N_DOF",
           "CONTROLLED_DOFS", "CONTROLLED_INDEX", "DOF_FORCE_UNITS"]

ETA_START = 0
NU_START = 6
#: Length of [eta, nu]: the rigid-body state, and the measurement vector.
N_POSE_VELOCITY = 12
#: Length of the measurement vector [eta, nu] (= :data:`N_POSE_VELOCITY`).
N_MEAS = N_POSE_VELOCITY
ACTUATORS_START = N_POSE_VELOCITY

#: The measured channels, in order: NED position, ZYX Euler angles, body velocities.
CHANNELS = ("x", "y", "z", "phi", "theta", "psi", "u", "v", "w", "p", "q", "r")
CHANNEL_UNITS = ("m", "m", "m", "rad", "rad", "rad", "m/s", "m/s", "m/s", "rad/s", "rad/s", "rad/s")

#: The reference vector: surge speed (m/s), heading (rad), depth (m, NED).
REFERENCE_NAMES = ("u_d", "psi_d", "z_d")
REFERENCE_UNITS = ("m/s", "rad", "m")
N_REF = 3

#: The 6-DOF generalised force's components (SNAME) and their units.
DOF_LABELS = ("X", "Y", "Z", "K", "M", "N")
DOF_FORCE_UNITS = ("N", "N", "N", "N m", "N m", "N m")
N_DOF = 6

#: Controlled DOFs: section name of a controller file -> index in (X, Y, Z, K, M, N).
CONTROLLED_DOFS = {"surge": 0, "heave": 2, "pitch": 4, "yaw": 5}
#: Their indices, surge first (a kernel constant).
CONTROLLED_INDEX = np.array(sorted(CONTROLLED_DOFS.values()), dtype=np.int64)

assert len(CHANNELS) == N_MEAS == len(CHANNEL_UNITS)
