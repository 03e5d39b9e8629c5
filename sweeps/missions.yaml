# A mission (issue 8, item 3) on two_bumps.yaml: the five-robot cluster finds the left hill's
# top, then descends the crest to the saddle and holds there, at three cluster sizes, without
# and with the paper's real-world effects.
overrides:
  - field=two_bumps_mission
  - cluster_size=0.4,0.5,0.6
  - noise=none,paper
  - trials=500
