# The seed paper's experiment (section 5), exactly as stated:
# eq. (28)-(31): k1 = k2 = 1 N/m, k3 = 30 N/m, m1 = m2 = 1 kg, force on mass 2, Q = I, R = 1,
# x0 = [0.1, 0, 0, 0]; at t = 30 s k3 drops to 0.3 N/m and the state is reset to x0.
# GPI: T = 6.6 s, n = 30, delta1 = 1e-10, delta2 = 1, W0 = 4 on x2'^2 (eq. 35: u0 = -4 x2').
name: paper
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
  # the project's learner with the paper's settings (delta1, delta2 normalized; docs/algorithm.md):
  # one improvement per window, fits at window ends only, no probing
  gpi:
    type: gpi
    mode: robust
    T: 6.6
    n: 30
    delta1: 1.0e-10
    delta2: 1.0
    detect_rise: 0      # the paper's rule: delta2 alone (no rise over the residual's own level)
    sweeps: 1
    eager: false
    probing: {kind: none}
    W0: [0, 0, 0, 0, 0, 0, 0, 0, 0, 4]
  # the literal algorithm of section 4.3, for comparison
  gpi_paper:
    type: gpi
    mode: paper
    T: 6.6
    n: 30
    delta1: 1.0e-10
    delta2: 1.0
    W0: [0, 0, 0, 0, 0, 0, 0, 0, 0, 4]
  # LQR designed for the healthy plant (eq. 4-5), never re-designed
  lqr:
    type: lqr
  # the stabilizing damping law the learners restart from (eq. 36)
  damping:
    type: linear
    K: [[0.0, 0.0, 0.0, 4.0]]
  # off-policy integral RL (Jiang & Jiang 2012): knows neither A nor B; probes 0.05 N for 4 s
  # after every (re)start, then runs its learned gain; fits at window ends only
  offpolicy:
    type: offpolicy
    T: 2.0
    n: 40
    delta2: 0.1
    detect_rise: 0
    eager: false
    initial_gain: [[0.0, 0.0, 0.0, 4.0]]
    probing: {kind: sines, amplitude: 0.05, duration: 4.0, components: 8, f_min: 0.1, f_max: 5.0, seed: 1,
              when: restart, scale: absolute}
