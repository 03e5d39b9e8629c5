# Adaptive navigation and cluster control as in the paper (Sections II-B to II-D).
v_x: 0.1        # m/s, Section II-C
v_y: 0.1        # m/s
omega_z: 0.3    # rad/s
margin: 0.0     # straddle criterion margin (footnote 2) [scalar units]
s_off: -1.0     # s when the criterion fails: -1 (paper) or 0
k_d: 1.0        # resolved-rate gains on shape errors [1/s] (ours; the paper gives none)
k_beta: 1.0
k_phi: 1.0
