# Three-wheel omnidrive robot (Section II-A). The paper gives no dimensions, motor data or
# gains; these are ours, for a small robot of the testbed's kind (Fig. 4; Tomer et al. 2018).
wheel_radius_m: 0.024        # 48 mm omni wheels
base_radius_m: 0.08          # wheel contact circle
alpha0_rad: 0.0              # wheel 1 on the body x axis; wheels 120 deg apart
body_radius_m: 0.1           # chassis radius (collisions, formation collapse)
motor_tau_s: 0.05            # small gear motor mechanical time constant
wheel_speed_max_rad_s: 16.7  # 0.4 m/s rim speed at full voltage
kp: 0.06                     # PI tuned for a critically damped loop: kp w_max = 1,
ki: 1.2                      # ki w_max = 20 /s, poles at -20 /s with motor_tau_s = 0.05
kd: 0.0
counts_per_rev: 2400         # quadrature encoder behind a gearbox
v_max_m_s: 0.3               # a later robot of the same lab drives at about 0.3 m/s
omega_max_rad_s: 2.0
# Commands beyond v_max_m_s or omega_max_rad_s: per_robot scales each robot's command on its
# own; formation scales every robot's by the one factor the fastest needs, so that the
# commanded formation is kept and the cluster slows (docs/paper.md: the paper says neither).
saturation: per_robot
