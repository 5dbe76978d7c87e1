# The seed paper's experiment (section 5) with the project's recommended learner settings (the defaults).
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
  # robust GPI with the defaults (docs/algorithm.md, "Defaults that learn"): only B and a
  # stabilizing W0 given; T = n * 0.05 s = 1.5 s, n = max(30, 3 L) = 30, 20 sweeps,
  # delta2 = 0.1 on 2 sub-intervals, early fits until the first update after a (re)start,
  # probing (8 sines, 0.05 of the state's size) switched on while the data do not excite
  # the basis and off once two updates agree
  gpi:
    type: gpi
    W0: [0, 0, 0, 0, 0, 0, 0, 0, 0, 4]
  # the defaults tuned for this experiment's re-learning (issue 12, goal 7): fits accepted up to
  # cond(Phi) = 1e10 instead of 1e8, so the first update after the damage comes 0.64 s after the
  # damage instead of 1.23 s (means over the probing seeds 0-7; J[30,60] 1.158 V*_d, the defaults 1.209).
  # For this noise-free 4-state plant at 1 kHz such fits are exact; not a default: on the suite's
  # 4-mass drifting chain it ends the first phase 2 % off K* (the defaults: 0.004 %), because a
  # fit's error grows with cond x the trapezoidal rule's O(h^2) row error (docs/algorithm.md)
  gpi_fast_relearn:
    type: gpi
    cond_max: 1.0e+10
    W0: [0, 0, 0, 0, 0, 0, 0, 0, 0, 4]
  # off-policy learner with the defaults: knows neither A nor B (T = 2 s, n = 40)
  offpolicy:
    type: offpolicy
    initial_gain: [[0.0, 0.0, 0.0, 4.0]]
  # the previous recommendation: T = 3.3 s, 20 sweeps, no probing, fits at window ends only
  gpi_windows:
    type: gpi
    T: 3.3
    n: 30
    delta2: 0.1
    detect_rise: 0      # as recommended then: delta2 alone
    sweeps: 20
    eager: false
    probing: {kind: none}
    W0: [0, 0, 0, 0, 0, 0, 0, 0, 0, 4]
  lqr:
    type: lqr
  damping:
    type: linear
    K: [[0.0, 0.0, 0.0, 4.0]]
