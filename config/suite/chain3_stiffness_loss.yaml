# Suite plant "chain3_stiffness_loss": 3 masses (n = 6, L = 21), springs wall-m1-m2-m3-wall,
# force on mass 3. At 30 s the middle spring k3 (m2-m3) loses 90 % (1 -> 0.1 N/m), state reset
# to x0.
# Safe policy: u = -x3' (a velocity gain of 1 damps these chains' slowest mode best).
name: chain3_stiffness_loss
description: 3-mass chain, spring k3 (m2-m3) loses 90 % at 30 s
duration: 60.0
rate_hz: 1000.0
plant:
  type: mass_spring
  masses: [1.0, 1.0, 1.0]
  springs: [1.0, 1.0, 1.0, 1.0]
  actuated: [3]
cost: {Q: 1.0, R: 1.0}
x0: [0.1, 0.0, 0.0, 0.0, 0.0, 0.0]
events:
  - {t: 30.0, set: {k3: 0.1}, reset_state: true}
controllers:
  gpi: {type: gpi, initial_gain: [[0, 0, 0, 0, 0, 1]]}
  offpolicy: {type: offpolicy, initial_gain: [[0, 0, 0, 0, 0, 1]]}
  adaptive_lqr: {type: adaptive_lqr, initial_gain: [[0, 0, 0, 0, 0, 1]]}
  adaptive_lqr_b: {type: adaptive_lqr, model: A, initial_gain: [[0, 0, 0, 0, 0, 1]]}
  lqr: {type: lqr}
  safe: {type: linear, K: [[0, 0, 0, 0, 0, 1]]}
