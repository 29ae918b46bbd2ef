# The simulated clock of vehicle-sim (hybridauv/<id>/clock on the JSON wire); the
# standard /clock (rosgraph_msgs/Clock) carries the time alone.
builtin_interfaces/Time clock   # simulated time
float64 rate                    # simulated seconds per wall-clock second
string epoch                    # id of this run of the simulator (changes on restart)
