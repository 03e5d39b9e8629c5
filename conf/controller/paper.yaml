# Adaptive navigation and cluster control as in the paper (Sections II-B to II-D).
law: null       # the shipped laws; MODULE:NAME runs a law of your own (docs/own-controller.md)
params: {}      # a law of your own's parameters, and their ranges
ranges: {}
v_x: 0.1        # m/s, Section II-C
v_y: 0.1        # m/s
omega_z: 0.3    # rad/s
margin: 0.0     # straddle criterion margin (footnote 2) [scalar units]
s_off: -1.0     # s when the criterion fails: -1 (paper) or 0
k_d: 1.0        # resolved-rate gains on shape errors [1/s] (ours; the paper gives none)
k_beta: 1.0
k_phi: 1.0
# Beyond the paper (jaxnav/model/navigation.py, supervisor.py); 0 everywhere is the paper's controller.
band: 0.0           # eqs. 3-5 reach their setpoints at this differential [scalar units]; 0: bang-bang
filter_tau_s: 0.0   # exponential filter on the readings [s]; 0: none
hysteresis: 0.0     # the criterion lets go below margin - hysteresis [scalar units]
dwell_s: 0.0        # the criterion must disagree with s this long before s switches [s]
size_rate_m_s: 0.0  # cluster-size law: fastest change [m/s]; 0: constant cluster_size
size_contrast: 0.15 # straddle contrast d (z1 - (z2 + z3) / 2) the size law holds [scalar units]
size_min_m: 0.3     # the size law's range [m]
size_max_m: 1.0
