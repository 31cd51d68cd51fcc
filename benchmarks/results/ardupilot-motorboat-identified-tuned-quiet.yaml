# Tuned by usv-companion tune; put these into the mission:
#   control:  {k1: 1.16, k2: 14.93, k3: 22.13}
#   guidance: {l1: 22.31, l2: 0.6796, l3: 0.6844, l4: 1.969}
# defaults were: ki_u 4, ki_r 4, ilos_kappa 0.5, k1 10, k2 20, k3 20, l1 10, l2 0.5, l3 1, l4 20
name: ardupilot-motorboat-identified-tuned-quiet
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
ki_u: 0.031637
ki_r: 0.047178
ilos_kappa: 4.241821
ilos_gate_m: 1.0
source: usv-companion identify
