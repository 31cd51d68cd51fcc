# paper-case2-line with the gains tune chose for ardupilot-motorboat-identified-tuned.yaml
# (--latency 0.15 --v-bias -0.07 --objective steady; benchmarks/results/identify.md).
# Liu et al. (2017), simulation Case 2: the straight line x_p = y_p = s / sqrt(2) (arc length s).
#   x(0) = 20 m, y(0) = 40 m, psi(0) = 0, u(0) = 0.5 m/s, v(0) = r(0) = 0, u_d = 5 m/s, s(0) = 0
#   s(0) = 0 starts the target 42.4 m behind the boat (x_e(0) = 42.4 m): see ERRATA.
usv_mission: 1
name: paper-case2-line-identified-tuned
frame: local
origin: {lat: 63.4389, lon: 10.3990}
vessel: cybership2-paper
defaults:
  speed: 5.0
  guidance: {law: improved-los, l1: 30.75, l2: 1.102, l3: 1.081, l4: 0.9327}
  control: {k1: 3.26, k2: 7.461, k3: 20.92}
  end: stop
legs:
  - line: {from: [0, 0], to: [400, 400]}
start:
  state: {x: 20, y: 40, psi_deg: 0, u: 0.5, v: 0, r: 0}
  s0: 0
