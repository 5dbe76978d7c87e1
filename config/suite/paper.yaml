# Suite plant "paper": the seed paper's experiment (section 5, eq. 28-31), as config/paper.yaml:
# 2 masses (n = 4, L = 10), k3 = 30 -> 0.3 N/m at 30 s (state reset to x0), force on mass 2.
# Learner entries give only type and initial_gain (the damping law u = -4 x2'; adaptive_lqr_b
# also model: A, the variant that knows B like gpi): every other
# setting is the learner's default. bench/suite.py runs every plant x learner.
name: paper
description: 2-mass chain, wall spring k3 30 -> 0.3 N/m at 30 s (the seed paper)
duration: 60.0
rate_hz: 1000.0
plant:
  type: mass_spring
  masses: [1.0, 1.0]
  springs: [1.0, 1.0, 30.0]
  actuated: [2]
cost: {Q: 1.0, R: 1.0}
x0: [0.1, 0.0, 0.0, 0.0]
events:
  - {t: 30.0, set: {k3: 0.3}, reset_state: true}
controllers:
  gpi: {type: gpi, initial_gain: [[0, 0, 0, 4]]}
  offpolicy: {type: offpolicy, initial_gain: [[0, 0, 0, 4]]}
  adaptive_lqr: {type: adaptive_lqr, initial_gain: [[0, 0, 0, 4]]}
  adaptive_lqr_b: {type: adaptive_lqr, model: A, initial_gain: [[0, 0, 0, 4]]}
  lqr: {type: lqr}
  safe: {type: linear, K: [[0, 0, 0, 4]]}
