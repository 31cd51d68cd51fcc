# Vessel profile identified by usv-companion identify
# model: rudder, quadratic damping (linearised at the log's speeds)
# held-out short-horizon RMS error (3.0 s): u 0.2482 m/s, v 0.1086 m/s, r 0.2748 rad/s
# actuator lag: 0.010 s
# d11q = 0.1589 N s^2/m^2 (quadratic term)
# d22q = 0.001 N s^2/m^2 (quadratic term)
# d33q = 0.001 N m s^2 (quadratic term)
name: ardupilot-motorboat-identified
m11: 1.0
m22: 2.0
m33: 0.05
d11: 0.922102
d22: 100.000088
d33: 1.000819
length_m: 1.0
propulsion: rudder
rudder_moment_coeff: 0.178837
thrust_fwd_max_n: 18.485758
thrust_rev_max_n: 20.8621
full_scale_tau_u: 18.485758
tau_u_max: 18.485758
tau_u_min: -20.8621
actuator_lag_s: 0.01
# integral action as the hand-made profile ardupilot-motorboat (not identified: tune sets it)
ki_u: 4.0
ki_r: 4.0
source: usv-companion identify
