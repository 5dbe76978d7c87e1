# Suite plant "well_damped": a 2-mass chain with a damper on each mass (k = 4, 2, 4 N/m,
# c1 = c2 = 3 N s/m; poles -1.5 +- 2.40j, -1.5 +- 1.32j: the state decays within about 2 s),
# force on mass 2. The learners start from the LQR gain designed for a slightly different
# model (c1 = 2.5). At 30 s damper c2 weakens from 3 to 1 N s/m, state reset to x0.
name: well_damped
description: well-damped 4-state plant (decays in ~2 s), damper c2 3 -> 1 at 30 s
duration: 60.0
rate_hz: 1000.0
plant:
  type: linear
  A: [[0, 1, 0, 0], [-6, -3, 2, 0], [0, 0, 0, 1], [2, 0, -6, -3]]
  B: [[0], [0], [0], [1]]
cost: {Q: 1.0, R: 1.0}
x0: [0.1, 0.0, 0.0, 0.0]
events:
  - {t: 30.0, set: {"A[4,4]": -1.0}, reset_state: true}
controllers:
  gpi: {type: gpi, initial_gain: [[0.01277726, 0.0108814, 0.09890972, 0.19340249]]}
  offpolicy: {type: offpolicy, initial_gain: [[0.01277726, 0.0108814, 0.09890972, 0.19340249]]}
  adaptive_lqr: {type: adaptive_lqr, initial_gain: [[0.01277726, 0.0108814, 0.09890972, 0.19340249]]}
  adaptive_lqr_b: {type: adaptive_lqr, model: A, initial_gain: [[0.01277726, 0.0108814, 0.09890972, 0.19340249]]}
  lqr: {type: lqr}
  safe: {type: linear, K: [[0.01277726, 0.0108814, 0.09890972, 0.19340249]]}
