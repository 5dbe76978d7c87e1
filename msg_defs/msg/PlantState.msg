# One sample of a simulated plant, published by plant_sim once per control period.
#
# Sample k carries the state x(t_k) and the force that was applied over the
# period [t_{k-1}, t_k) that led to it (zero-order hold). A controller answers
# sample k with a ForceCommand whose state_seq is k; the plant applies that
# command over [t_k, t_{k+1}).

# header.stamp: simulation time t_k = k / rate_hz of this sample.
# header.frame_id: name of the plant (its node namespace).
std_msgs/Header header

# Period index k (0 = initial state after start or reset).
uint64 seq

# State x(t_k) as measured (sensor.* parameters: noise; the plant keeps the true state),
# in the ordering of the plant model (mass_spring: [x1, v1, x2, v2, ...]).
float64[] x

# Force applied over [t_{k-1}, t_k) after saturation (N); length m.
float64[] u_applied

# Name of the controller whose command was applied over that period.
# "" when none was selected or none had answered yet (zero force);
# SOURCE_FAILSAFE when the plant applied its own safe damping law.
string controller
string SOURCE_FAILSAFE=failsafe

# Exact integral of x'Qx + u'Ru under the zero-order hold since the previously published
# sample (over [t_{k-1}, t_k) unless the sensor model dropped samples in between), with the
# plant's cost weights (parameters cost.q, cost.r) and the true state. For analysis only.
float64 step_cost

# Revision of the plant parameters: incremented at every damage injection or
# parameter reset; the values are on the latched topic plant_params.
uint32 revision

# Bit flags describing this sample.
uint8 flags
uint8 FLAG_DAMAGED=1        # the plant parameters differ from the configured nominal ones
uint8 FLAG_STATE_RESET=2    # x was reset at this sample (x is not the continuation of x_{k-1})
uint8 FLAG_FAILSAFE=4       # the applied force came from the fail-safe damping law
uint8 FLAG_SATURATED=8      # the commanded force was clipped to the actuator limits
uint8 FLAG_SWITCHED=16      # the selected controller changed at this period
uint8 FLAG_LOCKSTEP=32      # a lockstep plant: it steps as soon as this sample is answered (answer once)

# System (wall) clock at publish time, for latency measurement.
builtin_interfaces/Time publish_stamp

# Seconds from the publication of sample k-1 to the arrival, at the plant, of the
# command that answered it and was applied; NaN when that command never arrived.
float64 command_latency

# True when the applied command answered sample k-1 (it arrived in time).
bool command_on_time

# Cumulative number of periods since start in which no command answering the
# previous sample had arrived from the selected controller when the step was due.
uint64 missed_periods
