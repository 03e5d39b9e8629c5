# @package _global_
# The paper's field of the scenario (Appendix B, Tables 9-10): scenario.field_preset, or
# field.preset=N to print another experiment's field.
field:
  kind: paper
  preset: null
