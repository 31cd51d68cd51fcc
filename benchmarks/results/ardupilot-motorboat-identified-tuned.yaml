# Tuned by usv-companion tune; put these into the mission:
#   control:  {k1: 3.26, k2: 7.461, k3: 20.92}
#   guidance: {l1: 30.75, l2: 1.102, l3: 1.081, l4: 0.9327}
# defaults were: ki_u 4, ki_r 4, ilos_kappa 0.5, k1 10, k2 20, k3 20, l1 10, l2 0.5, l3 1, l4 20
name: ardupilot-motorboat-identified-tuned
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
ki_u: 0.000194
ki_r: 0.634772
ilos_kappa: 1.876765
ilos_gate_m: 1.0
source: usv-companion identify
