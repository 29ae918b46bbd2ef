# Measured actuator states (the actuator_feedback of a measurement).
std_msgs/Header header
hybridauv_msgs/ActuatorValue[] actuators
