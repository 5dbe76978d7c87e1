# Suite plant "stable_k0_zero": an open-loop stable 3-state plant (poles -0.48 +- 0.93j, -0.85)
# started from K0 = 0 (no control: the open loop is the safe policy). At 30 s the damping term
# A[2,2] drops from -0.5 to -0.1 (poles -0.28 +- 0.91j, -0.84), state reset to x0.
name: stable_k0_zero
description: open-loop stable 3-state plant from K0 = 0, damping A[2,2] -0.5 -> -0.1 at 30 s
duration: 60.0
rate_hz: 1000.0
plant:
  type: linear
  A: [[-0.5, 1, 0], [-1, -0.5, 0.5], [0, 0.3, -0.8]]
  B: [[0], [1], [0.5]]
cost: {Q: 1.0, R: 1.0}
x0: [0.1, 0.0, 0.0]
events:
  - {t: 30.0, set: {"A[2,2]": -0.1}, reset_state: true}
controllers:
  gpi: {type: gpi, initial_gain: [[0, 0, 0]]}
  offpolicy: {type: offpolicy, initial_gain: [[0, 0, 0]]}
  adaptive_lqr: {type: adaptive_lqr, initial_gain: [[0, 0, 0]]}
  adaptive_lqr_b: {type: adaptive_lqr, model: A, initial_gain: [[0, 0, 0]]}
  lqr: {type: lqr}
  safe: {type: linear, K: [[0, 0, 0]]}
