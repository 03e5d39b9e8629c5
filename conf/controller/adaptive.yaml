# Adaptive cluster size (the paper's conclusion): hold the straddle contrast at three banding
# sigmas, so the flanks' difference stands clear of the print noise.
defaults:
  - paper
  - _self_
size_rate_m_s: 0.02
size_contrast: 0.15
size_min_m: 0.4     # robots 0.2 m across: below about 0.4 m neighbours collide (min_separation_m)
size_max_m: 1.0
