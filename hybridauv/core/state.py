"""The layout of the plant state, named once.

x = [eta (6), nu (6), actuator states (n_act)]: eta = NED position (m) and ZYX Euler angles
(rad), nu = body velocity (m/s, rad/s), then one state per actuator in the vehicle file's
order (rpm, N or rad). The measurement a controller sees is x[:N_POSE_VELOCITY] = [eta, nu].
"""

ETA_START = 0
NU_START = 6
#: Length of [eta, nu]: the rigid-body state, and the measurement vector.
N_POSE_VELOCITY = 12
ACTUATORS_START = N_POSE_VELOCITY
