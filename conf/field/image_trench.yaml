# @package _global_
# A new printed field (conf/field/images/trench.png, 128 x 128 px, 8-bit, written by
# `python -m analysis.field_images`): an S-shaped trench x = 0.7 sin(pi y / 2.5) m, a Gaussian
# groove 0.35 grey deep (sigma 0.3 m) in a floor that brightens by 0.06 per m towards +y.
# The cluster climbs it (trench ascent) from y = -1.25 m to where it leaves the inset mat.
field:
  kind: image
  image: images/trench.png
  half_size_m: 2.5
  centerline: [
    [-0.0000, -2.5000], [-0.0822, -2.4063], [-0.1638, -2.3120], [-0.2440, -2.2166],
    [-0.3221, -2.1195], [-0.3972, -2.0199], [-0.4680, -1.9173], [-0.5331, -1.8111],
    [-0.5908, -1.7006], [-0.6387, -1.5855], [-0.6743, -1.4661], [-0.6952, -1.3433],
    [-0.6995, -1.2188], [-0.6868, -1.0949], [-0.6582, -0.9737], [-0.6161, -0.8564],
    [-0.5630, -0.7436], [-0.5013, -0.6353], [-0.4332, -0.5310], [-0.3601, -0.4300],
    [-0.2834, -0.3317], [-0.2041, -0.2355], [-0.1231, -0.1407], [-0.0412, -0.0468],
    [0.0412, 0.0468], [0.1231, 0.1407], [0.2041, 0.2355], [0.2834, 0.3317], [0.3601, 0.4300],
    [0.4332, 0.5310], [0.5013, 0.6353], [0.5630, 0.7436], [0.6161, 0.8564], [0.6582, 0.9737],
    [0.6868, 1.0949], [0.6995, 1.2188], [0.6952, 1.3433], [0.6743, 1.4661], [0.6387, 1.5855],
    [0.5908, 1.7006], [0.5331, 1.8111], [0.4680, 1.9173], [0.3972, 2.0199], [0.3221, 2.1195],
    [0.2440, 2.2166], [0.1638, 2.3120], [0.0822, 2.4063], [0.0000, 2.5000]]
scenario:
  name: image_trench
  direction: -1                # trench ascent
  cluster_size: 0.7            # as for the paper's trenches
  start_v: 1.4644              # arc length [m] at (-0.7, -1.25) m
  start_lateral_m: 0.3
  goal: end
  goal_inset_m: 1.2
