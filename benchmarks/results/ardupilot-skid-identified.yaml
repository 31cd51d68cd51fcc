# Vessel profile identified by usv-companion identify
# model: skid, quadratic damping (linearised at the log's speeds)
# held-out short-horizon RMS error (3.0 s): u 0.5194 m/s, v 0.1782 m/s, r 0.6594 rad/s
# actuator lag: 0.010 s
# d11q = 0.1082 N s^2/m^2 (quadratic term)
# d22q = 0.001 N s^2/m^2 (quadratic term)
# d33q = 0.001 N m s^2 (quadratic term)
name: ardupilot-skid-identified
m11: 1.0
m22: 2.0
m33: 0.05
d11: 0.86624
d22: 100.000134
d33: 1.001606
length_m: 2.0
propulsion: skid
thruster_y_m: 0.347173
thrust_fwd_max_n: 8.217921
thrust_rev_max_n: 10.79066
full_scale_tau_u: 16.435843
full_scale_tau_r: 5.706083
tau_u_max: 16.435843
tau_u_min: -21.58132
tau_r_max: 6.599269
source: usv-companion identify
