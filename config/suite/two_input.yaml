# Suite plant "two_input": a 3-mass chain (n = 6) with a force on mass 1 and one on mass 3
# (m = 2, R = I). At 30 s the spring k2 (m1-m2) loses 80 % (1 -> 0.2 N/m), state reset to x0.
# Safe policy: u1 = -4 x1', u2 = -4 x3'.
name: two_input
description: 3-mass chain with two actuators (m = 2), k2 loses 80 % at 30 s
duration: 60.0
rate_hz: 1000.0
plant:
  type: mass_spring
  masses: [1.0, 1.0, 1.0]
  springs: [1.0, 1.0, 1.0, 1.0]
  actuated: [1, 3]
cost: {Q: 1.0, R: 1.0}
x0: [0.1, 0.0, 0.0, 0.0, 0.0, 0.0]
events:
  - {t: 30.0, set: {k2: 0.2}, reset_state: true}
controllers:
  gpi: {type: gpi, initial_gain: [[0, 4, 0, 0, 0, 0], [0, 0, 0, 0, 0, 4]]}
  offpolicy: {type: offpolicy, initial_gain: [[0, 4, 0, 0, 0, 0], [0, 0, 0, 0, 0, 4]]}
  adaptive_lqr: {type: adaptive_lqr, initial_gain: [[0, 4, 0, 0, 0, 0], [0, 0, 0, 0, 0, 4]]}
  adaptive_lqr_b: {type: adaptive_lqr, model: A, initial_gain: [[0, 4, 0, 0, 0, 0], [0, 0, 0, 0, 0, 4]]}
  lqr: {type: lqr}
  safe: {type: linear, K: [[0, 4, 0, 0, 0, 0], [0, 0, 0, 0, 0, 4]]}
