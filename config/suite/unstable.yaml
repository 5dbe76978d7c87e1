# Suite plant "unstable": an open-loop unstable 3-state plant (x''' = a x - 2 x'' ... in
# companion form: x1' = x2, x2' = x3, x3' = a x1 - 2 x2 - x3 + u; a = 1: one real pole at +0.39)
# started from the stabilizing K0 = [6, 6, 3] (closed-loop poles -1, -1.5 +- 1.66j). At 30 s
# a grows to 2 (pole at +0.65; K0 still stabilizes it: -0.70, -1.65 +- 1.72j), state reset.
name: unstable
description: open-loop unstable 3-state plant, stabilizing K0, instability grows at 30 s
duration: 60.0
rate_hz: 1000.0
plant:
  type: linear
  A: [[0, 1, 0], [0, 0, 1], [1, -2, -1]]
  B: [[0], [0], [1]]
cost: {Q: 1.0, R: 1.0}
x0: [0.1, 0.0, 0.0]
events:
  - {t: 30.0, set: {"A[3,1]": 2.0}, reset_state: true}
controllers:
  gpi: {type: gpi, initial_gain: [[6, 6, 3]]}
  offpolicy: {type: offpolicy, initial_gain: [[6, 6, 3]]}
  adaptive_lqr: {type: adaptive_lqr, initial_gain: [[6, 6, 3]]}
  adaptive_lqr_b: {type: adaptive_lqr, model: A, initial_gain: [[6, 6, 3]]}
  lqr: {type: lqr}
  safe: {type: linear, K: [[6, 6, 3]]}
