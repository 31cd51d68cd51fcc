# Vessel profile identified by usv-companion identify
# model: skid, quadratic damping (linearised at the log's speeds)
# held-out short-horizon RMS error (3.0 s): u 0.5194 m/s, v 0.1782 m/s, r 0.6594 rad/s
# actuator lag: 0.010 s
# d11q = 0.1082 N s^2/m^2 (quadratic term)
# d22q = 0.001 N s^2/m^2 (quadratic term)
# d33q = 0.001 N m s^2 (quadratic term)
# sideslip R^2 (v explained by lagged u r): 0.17, sway written: soft (no sideslip)
# integral action from ardupilot-motorboat-skid (not identified: tune sets it)
# fitted by benchmarks/identify_ardupilot.py from tests/fixtures/identify/ardupilot-skid-live.csv
name: ardupilot-skid-identified
m11: 1.0
m22: 10.0
m33: 16.124284
d11: 0.866241
d22: 1.0
d33: 323.003484
length_m: 2.0
propulsion: skid
thruster_y_m: 111.958544
thrust_fwd_max_n: 8.21792
thrust_rev_max_n: 10.790668
full_scale_tau_u: 16.43584
full_scale_tau_r: 1840.132739
tau_u_max: 16.43584
tau_u_min: -21.581337
tau_r_max: 2128.173899
ki_u: 4.0
ki_r: 4.0
ilos_kappa: 0.5
ilos_gate_m: 1.0
source: usv-companion identify
