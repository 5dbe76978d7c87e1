# The paper's experiment seen through a noisy, lossy sensor: sigma = 1e-4 on every state, 10 %
# of the samples dropped (seeded), with the learner settings recommended for noisy data.
# Plant, cost, x0 and damage are those of config/paper.yaml:
# eq. (28)-(31): k1 = k2 = 1 N/m, k3 = 30 N/m, m1 = m2 = 1 kg, force on mass 2, Q = I, R = 1,
# x0 = [0.1, 0, 0, 0]; at t = 30 s k3 drops to 0.3 N/m and the state is reset to x0.
name: noisy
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
sensor:
  noise_std: 1.0e-4
  drop_rate: 0.1
  seed: 1
controllers:
  # robust GPI for noisy data (docs/algorithm.md, "Sensor noise"): prefilter (tau = 0.1 s) on
  # states and inputs, probing for 12 s after every (re)start (fits at window ends only), 6 windows of memory, detection
  # at a 30 % residual on 3 sub-intervals in a row, sweeps stop at a 1 % value rise
  gpi:
    type: gpi
    mode: robust
    T: 4.0
    n: 40
    delta1: 1.0e-10
    delta2: 0.3
    detect_consecutive: 3
    sweeps: 20
    memory: 6
    monotone_tol: 0.01
    filter_tau: 0.1
    eager: false
    probing: {kind: sines, amplitude: 0.2, duration: 12.0, components: 8, f_min: 0.1, f_max: 5.0, seed: 1,
              when: restart, scale: absolute}
    W0: [0, 0, 0, 0, 0, 0, 0, 0, 0, 4]
  lqr:
    type: lqr
  damping:
    type: linear
    K: [[0.0, 0.0, 0.0, 4.0]]
