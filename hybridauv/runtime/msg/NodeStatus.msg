# Health and internals of the onboard node, every control period (hybridauv/<id>/status).
# The controller's internals keep the vehicle's conventions (body FRD, SNAME order
# X Y Z K M N); they are not poses and are not converted to FLU.
std_msgs/Header header
string node
string state                  # waiting, control, hold, resuming, safe, shutdown
string health                 # ok, degraded, safe
# condition flags (docs/onboard.md, status.flags)
bool flag_measurement_timeout
bool flag_measurement_missing
bool flag_reference_missing
bool flag_residual
bool flag_output_limited
bool flag_schema_mismatch
bool flag_implausible
bool flag_clock_refused
bool flag_duplicate_node
float64[3] reference          # u_d m/s, psi_d rad (NED), z_d m (down)
float64 eps                   # surface share eps(u), 1
float64 theta_d               # desired pitch, rad (NED/FRD)
float64[6] errors             # control error per DOF
float64[6] demand             # generalised force demand, N and N m (FRD)
float64[6] residual           # demand the actuators could not meet, N and N m (FRD)
uint64 measurements
uint64 references
uint64 stale
uint64 malformed
string[] malformed_reasons     # refused messages by reason: the reasons
uint64[] malformed_counts      # ... and their counts
string last_error
uint64 deadline_ticks
uint64 deadline_misses
float64 lateness_p50_ms
float64 lateness_max_ms
float64 jitter_ms
float64 compute_p99_ms
