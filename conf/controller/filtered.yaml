# The paper's laws on readings through an exponential filter (Section IV-E: sensor noise).
defaults:
  - paper
  - _self_
filter_tau_s: 0.5
