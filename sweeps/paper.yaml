# The paper's four experiments (Section IV) at their cluster sizes, noise-free and with the
# paper's effects.
overrides:
  - scenario=exp1,exp2,exp3,exp4
  - noise=none,paper
