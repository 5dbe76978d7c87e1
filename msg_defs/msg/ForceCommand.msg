# Force command from a controller to a plant, answering one PlantState.

# header.stamp: the stamp (simulation time t_k) of the PlantState this answers.
std_msgs/Header header

# seq of the PlantState this command answers; the plant applies it over [t_k, t_{k+1}).
uint64 state_seq

# Commanded force (N), length m (number of plant inputs).
float64[] u

# Name of the controller that computed it; the plant applies only the selected source.
string source
