# Suite plant "duffing": a 2-mass chain (n = 4) whose middle spring is also cubic (Duffing):
# force k2 d + c2 d^3 with k2 = 1 N/m, c2 = 2 N/m^3, d = q2 - q1; k1 = 1, k3 = 3 N/m, force on
# mass 2. From x0 = [0.5, 0, 0, 0] the cubic force (0.25 N at d = 0.5) is half the linear one.
# At 120 s the wall spring k3 loses 90 % (3 -> 0.3 N/m), state reset to x0 (phases of 120 s: under the
# safe policy the slowest mode decays at 0.059 1/s, so in 30 s the state stays where the cubic
# spring matters, and the local optimum shows only once it has decayed). K* and V* are those
# of the linearization at x = 0 (the quadratic part of the nonlinear optimal value). The GPI
# entry uses the even polynomial basis of degrees 2 and 4 (L = 45), the structure of this
# plant's value function; its reported gain is the linear part of its policy at x = 0.
name: duffing
description: 2-mass chain with a cubic middle spring (c2 = 2 N/m^3), k3 3 -> 0.3 N/m at 120 s
duration: 240.0
rate_hz: 1000.0
plant:
  type: duffing_chain
  masses: [1.0, 1.0]
  springs: [1.0, 1.0, 3.0]
  cubic: [0.0, 2.0, 0.0]
  actuated: [2]
cost: {Q: 1.0, R: 1.0}
x0: [0.5, 0.0, 0.0, 0.0]
events:
  - {t: 120.0, set: {k3: 0.3}, reset_state: true}
controllers:
  gpi: {type: gpi, initial_gain: [[0, 0, 0, 4]], basis: {type: polynomial, degrees: [2, 4]}}
  offpolicy: {type: offpolicy, initial_gain: [[0, 0, 0, 4]]}
  adaptive_lqr: {type: adaptive_lqr, initial_gain: [[0, 0, 0, 4]]}
  adaptive_lqr_b: {type: adaptive_lqr, model: A, initial_gain: [[0, 0, 0, 4]]}
  lqr: {type: lqr}
  safe: {type: linear, K: [[0, 0, 0, 4]]}
