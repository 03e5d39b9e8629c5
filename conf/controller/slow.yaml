# Slow switching (Section II-B): hysteresis and a dwell time on the state machine.
defaults:
  - paper
  - _self_
hysteresis: 0.05   # one banding sigma
dwell_s: 0.5       # five servo periods
