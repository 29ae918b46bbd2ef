# The onboard node's command of one control period (hybridauv/<id>/command).
std_msgs/Header header                    # stamp: the period's start; frame_id: empty
string node                               # id of the onboard node
string instance                           # id of this run of the node (a second node with the same id is refused)
string mode                               # control, hold, resuming, safe or shutdown
string safe_action                        # the vehicle's safe action when mode is safe or shutdown, else empty
int64 measurement_seq                     # seq of the measurement used, -1 if none
hybridauv_msgs/ActuatorValue[] actuators  # one per actuator of the vehicle
