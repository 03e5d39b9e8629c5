# Fields from images and from YAML (conf/field/), with the paper's effects: exp 4's formula
# (field=paper under scenario=exp4) next to the same field printed from an image, a Gaussian
# ridge, two Gaussian hills with a saddle, and a new printed S-shaped trench. Fields of all
# three kinds: one compiled program.
overrides:
  - field=paper,image_exp4,ridge,two_bumps,image_trench
  - noise=paper
