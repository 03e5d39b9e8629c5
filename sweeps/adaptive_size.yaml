# Adaptive cluster size against fixed sizes on the two cubic ridges (wide exp 3, narrow exp 4),
# from sizes too small, right and too large, with the paper's effects.
overrides:
  - scenario=exp3,exp4
  - cluster_size=0.4,0.6,0.8
  - controller=paper,adaptive
  - noise=paper
