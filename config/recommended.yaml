# The seed paper's experiment (section 5) with the project's recommended learner settings.
# Plant, cost, x0 and damage are those of config/paper.yaml:
# eq. (28)-(31): k1 = k2 = 1 N/m, k3 = 30 N/m, m1 = m2 = 1 kg, force on mass 2, Q = I, R = 1,
# x0 = [0.1, 0, 0, 0]; at t = 30 s k3 drops to 0.3 N/m and the state is reset to x0.
name: recommended
description: Two-mass three-spring oscillator, sudden loss of stiffness k3 30 -> 0.3 N/m at 30 s
duration: 60.0
rate_hz: 1000.0
plant:
  type: mass_spring
  masses: [1.0, 1.0]
  springs: [1.0, 1.0, 30.0]
  actuated: [2]
cost:
  Q: [1.0, 1.0, 1.0, 1.0]
  R: 1.0
x0: [0.1, 0.0, 0.0, 0.0]
events:
  - t: 30.0
    set: {k3: 0.3}
    reset_state: true
controllers:
  # robust GPI, recommended settings (docs/algorithm.md explains each choice):
  # shorter windows (3.3 s still cover the slow mode's excitation after a restart),
  # policy-improvement sweeps on each window, detection at 10 % normalized residual.
  gpi:
    type: gpi
    mode: robust
    T: 3.3
    n: 30
    delta1: 1.0e-10
    delta2: 0.1
    detect_consecutive: 2
    sweeps: 20
    cond_max: 1.0e8
    W0: [0, 0, 0, 0, 0, 0, 0, 0, 0, 4]
  lqr:
    type: lqr
  damping:
    type: linear
    K: [[0.0, 0.0, 0.0, 4.0]]
