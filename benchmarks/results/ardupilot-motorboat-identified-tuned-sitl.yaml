# Tuned on ArduPilot SITL by benchmarks/tune_ardupilot.py (trial 9, median steady RMS 0.0027 m); put these into the mission:
#   control:  {k1: 5.22, k2: 17.8, k3: 10.22}
#   guidance: {l1: 8.266, l2: 0.6756, l3: 1.939, l4: 27.05}
# defaults were: k1 10, k2 20, k3 20, l1 10, l2 0.5, l3 1, l4 20, ki_u 4, ki_r 4, ilos_kappa 0.5
name: ardupilot-motorboat-identified-tuned-sitl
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
ki_u: 2.133649
ki_r: 6.815135
ilos_kappa: 0.868241
ilos_gate_m: 1.0
source: usv-companion identify
