# Controllers beyond bang-bang on the paper's four experiments, with the paper's effects.
overrides:
  - scenario=exp1,exp2,exp3,exp4
  - controller=paper,proportional,filtered,slow
  - noise=paper
