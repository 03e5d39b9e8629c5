# Extremum finding and contour following (issue 8, item 1) with the three-robot triangle on
# conf/field/hill_top.yaml's hill and pit, under the paper's real-world effects: climb to the
# top, descend to the bottom, circle the hill on z = 0.5, at three cluster sizes, with the
# bang-bang and the saturated proportional (band 0.1) laws.
overrides:
  - field=hill_top,pit_bottom,hill_contour
  - cluster_size=0.3,0.5,0.8
  - controller=paper,proportional
  - noise=paper
  - trials=500
