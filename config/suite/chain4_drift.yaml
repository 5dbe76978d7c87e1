# Suite plant "chain4_drift": 4 masses (n = 8, L = 36), force on mass 4. From 30 s the spring k2
# (m1-m2) drifts linearly from 1 to 0.2 N/m over 10 s (a ramp, not a step; the state is reset
# to x0 when the drift starts), then stays at 0.2. Phases: [0, 30) nominal, [30, 40) drift
# (K* of the plant it drifts to), [40, 70) constant.
# Safe policy: u = -x4' (a velocity gain of 1 damps these chains' slowest mode best).
name: chain4_drift
description: 4-mass chain, spring k2 drifts 1 -> 0.2 N/m over 10 s from 30 s
duration: 70.0
rate_hz: 1000.0
plant:
  type: mass_spring
  masses: [1.0, 1.0, 1.0, 1.0]
  springs: [1.0, 1.0, 1.0, 1.0, 1.0]
  actuated: [4]
cost: {Q: 1.0, R: 1.0}
x0: [0.1, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
events:
  - {t: 30.0, set: {k2: 0.2}, ramp: 10.0, reset_state: true}
controllers:
  gpi: {type: gpi, initial_gain: [[0, 0, 0, 0, 0, 0, 0, 1]]}
  offpolicy: {type: offpolicy, initial_gain: [[0, 0, 0, 0, 0, 0, 0, 1]]}
  adaptive_lqr: {type: adaptive_lqr, initial_gain: [[0, 0, 0, 0, 0, 0, 0, 1]]}
  adaptive_lqr_b: {type: adaptive_lqr, model: A, initial_gain: [[0, 0, 0, 0, 0, 0, 0, 1]]}
  lqr: {type: lqr}
  safe: {type: linear, K: [[0, 0, 0, 0, 0, 0, 0, 1]]}
