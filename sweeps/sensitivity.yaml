# Cluster size x noise level on the narrow ridge with its saddle (exp 4).
overrides:
  - scenario=exp4
  - cluster_size=0.3,0.4,0.5,0.6,0.7,0.8
  - noise=none,paper,harsh
