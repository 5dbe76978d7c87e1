# Diagnostics of a learning controller (GPI or off-policy), published by
# gpi_controller at every learner event and at a low rate otherwise.

# header.stamp: simulation time of the sample at which the event happened.
std_msgs/Header header

# Controller name (same as ForceCommand.source).
string source

# Learner iteration: number of accepted weight updates since start.
uint32 iteration

# What happened at this sample; one of the EVENT_* constants.
string event
string EVENT_UPDATE=update      # weights re-fitted from the finished window
string EVENT_HALT=halt          # residual below delta1: weights kept
string EVENT_RESTART=restart    # change detected: weights reset to the stabilizing W0
string EVENT_REJECTED=rejected  # window refused (excitation, definiteness, finiteness)
string EVENT_STATUS=status      # periodic report, nothing happened
string EVENT_STALLED=stalled    # the learner cannot learn with its settings (said once per episode)
string EVENT_WITHDRAWN=withdrawn  # an estimate that did not predict its policy's data while the plant did not change: taken back

# Human-readable reason for the event (e.g. "cond(Phi)=3e9 > 1e8").
string reason

# Residual norm ||eps|| (eq. 22) that triggered the decision, and the same normalized
# by the window (or sub-interval) cost ||Psi|| (dimensionless).
float64 residual
float64 residual_normalized

# Condition number of the regression matrix Phi of the finished window (NaN if none).
float64 cond_phi

# Current value-function weights W (length L) and the policy gain K (m x n, row-major).
float64[] weights
float64[] gain
uint32 gain_rows
uint32 gain_cols

# Non-empty while the learner cannot learn (windows refused in a row while learning, with
# probing off, capped or not enough): why, and the setting that would help. Cleared by the
# next accepted update or restart. The same text is the reason of the EVENT_STALLED message.
string notice

# True while the learner adds its probing signal to the command.
bool probing
