# Tuned by usv-companion tune; put these into the mission:
#   control:  {k1: 8.863, k2: 24.16, k3: 14.9}
#   guidance: {l1: 48.91, l2: 0.3774, l3: 1.569, l4: 13.06}
# defaults were: ki_u 4, ki_r 4, k1 10, k2 20, k3 20, l1 10, l2 0.5, l3 1, l4 20
name: ardupilot-motorboat-identified-tuned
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
ki_u: 6.776674
ki_r: 35.385267
source: usv-companion identify
