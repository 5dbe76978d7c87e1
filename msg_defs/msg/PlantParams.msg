# Active parameters and linear model of a plant, published by plant_sim on the
# latched (transient local) topic plant_params at start and after every change.

# header.stamp: simulation time at which these parameters became active.
std_msgs/Header header

# Same counter as PlantState.revision; 0 = configured nominal parameters.
uint32 revision

# Named physical parameters (mass_spring: m1..mN, k1..k{N+1}); empty for a plain linear plant.
string[] names
float64[] values

# Continuous-time model x' = A x + B u of the active parameters, row-major.
uint32 n                     # state dimension
uint32 m                     # input dimension
float64[] a                  # A, n*n values
float64[] b                  # B, n*m values

# Cost weights used for PlantState.step_cost, row-major.
float64[] q                  # Q, n*n values
float64[] r                  # R, m*m values
