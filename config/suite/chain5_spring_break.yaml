# Suite plant "chain5_spring_break": 5 masses (n = 10, L = 55), force on the last mass. At 60 s
# the left wall spring k1 breaks (1 -> 0 N/m; the chain then hangs on the right wall only),
# state reset to x0. Phases of 60 s: the model-free learners' first fit after the break needs about
# 30 s of probed rows (55 + 10 unknowns, slow modes of 0.05 Hz); 30 s phases end before it.
# Safe policy: u = -x5' (a velocity gain of 1 damps these chains' slowest mode best).
name: chain5_spring_break
description: 5-mass chain, wall spring k1 breaks (1 -> 0 N/m) at 60 s
duration: 120.0
rate_hz: 1000.0
plant:
  type: mass_spring
  masses: [1.0, 1.0, 1.0, 1.0, 1.0]
  springs: [1.0, 1.0, 1.0, 1.0, 1.0, 1.0]
  actuated: [5]
cost: {Q: 1.0, R: 1.0}
x0: [0.1, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
events:
  - {t: 60.0, set: {k1: 0.0}, reset_state: true}
controllers:
  gpi: {type: gpi, initial_gain: [[0, 0, 0, 0, 0, 0, 0, 0, 0, 1]]}
  offpolicy: {type: offpolicy, initial_gain: [[0, 0, 0, 0, 0, 0, 0, 0, 0, 1]]}
  adaptive_lqr: {type: adaptive_lqr, initial_gain: [[0, 0, 0, 0, 0, 0, 0, 0, 0, 1]]}
  adaptive_lqr_b: {type: adaptive_lqr, model: A, initial_gain: [[0, 0, 0, 0, 0, 0, 0, 0, 0, 1]]}
  lqr: {type: lqr}
  safe: {type: linear, K: [[0, 0, 0, 0, 0, 0, 0, 0, 0, 1]]}
