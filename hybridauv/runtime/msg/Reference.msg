# The references of the onboard node (hybridauv/<id>/reference): mission quantities, not
# frame vectors, so they keep the vehicle's conventions.
std_msgs/Header header
float64 surge_speed   # u_d, m/s
float64 heading       # psi_d, rad: compass heading, from north clockwise (NED yaw)
float64 depth         # z_d, m below the surface (NED z)
