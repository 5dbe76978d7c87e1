# Suite plant "chain6_two_damages": 6 masses (n = 12, L = 78), force on the last mass. Two
# damages in a row, each with the state reset to x0: at 60 s spring k2 (m1-m2) loses 70 %
# (1 -> 0.3 N/m), at 120 s mass m1 grows from 1 to 2 kg (added mass). Phases of 60 s: with 78
# value weights the model-free learners' first fit needs 40-50 s of probed rows (30 s phases end before it).
# Safe policy: u = -x6' (a velocity gain of 1 damps these chains' slowest mode best).
name: chain6_two_damages
description: 6-mass chain, k2 loses 70 % at 60 s, then m1 doubles at 120 s
duration: 180.0
rate_hz: 1000.0
plant:
  type: mass_spring
  masses: [1.0, 1.0, 1.0, 1.0, 1.0, 1.0]
  springs: [1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0]
  actuated: [6]
cost: {Q: 1.0, R: 1.0}
x0: [0.1, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
events:
  - {t: 60.0, set: {k2: 0.3}, reset_state: true}
  - {t: 120.0, set: {m1: 2.0}, reset_state: true}
controllers:
  gpi: {type: gpi, initial_gain: [[0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 1]]}
  offpolicy: {type: offpolicy, initial_gain: [[0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 1]]}
  adaptive_lqr: {type: adaptive_lqr, initial_gain: [[0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 1]]}
  adaptive_lqr_b: {type: adaptive_lqr, model: A, initial_gain: [[0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 1]]}
  lqr: {type: lqr}
  safe: {type: linear, K: [[0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 1]]}
