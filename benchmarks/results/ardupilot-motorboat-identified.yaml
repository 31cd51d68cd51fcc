# Vessel profile identified by usv-companion identify
# model: rudder, quadratic damping (linearised at the log's speeds)
# held-out short-horizon RMS error (3.0 s): u 0.3020 m/s, v 0.1090 m/s, r 0.2501 rad/s
# actuator lag: 0.010 s
# d11q = 0.1355 N s^2/m^2 (quadratic term)
# d22q = 0.001 N s^2/m^2 (quadratic term)
# d33q = 0.001 N m s^2 (quadratic term)
# sideslip R^2 (v explained by lagged u r): 0.17, sway written: soft (no sideslip)
# integral action from ardupilot-motorboat (not identified: tune sets it)
# fitted by benchmarks/identify_ardupilot.py from tests/fixtures/identify/ardupilot-motorboat-live.csv
name: ardupilot-motorboat-identified
m11: 1.0
m22: 10.0
m33: 20.997764
d11: 0.923583
d22: 1.0
d33: 420.299255
length_m: 1.0
propulsion: rudder
rudder_moment_coeff: 328.235949
rudder_speed_exponent: 1.0
thrust_fwd_max_n: 18.171559
thrust_rev_max_n: 20.956114
full_scale_tau_u: 18.171559
tau_u_max: 18.171559
tau_u_min: -20.956114
actuator_lag_s: 0.01
ki_u: 4.0
ki_r: 4.0
ilos_kappa: 0.5
ilos_gate_m: 1.0
source: usv-companion identify
