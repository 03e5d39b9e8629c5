# python -m jaxnav.learn 
# the learned policy is better than the paper's law (exp1: better: lower tracking RMS; exp2: better: lower tracking RMS; exp3: better: lower tracking RMS; exp4: better: more successes)
law: jaxnav.learn.policy:mlp
params:
  weights: learned.npz
  feature_scale: 0.1
  v_long_m_s: 0.1
  v_lat_m_s: 0.1
  omega_rad_s: 0.3
