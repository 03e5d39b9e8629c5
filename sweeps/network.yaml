# Servo latency x packet dropout on exp 4 with the paper's sensing effects.
overrides:
  - scenario=exp4
  - noise=paper
  - noise.latency_s=0.0,0.1,0.2,0.4
  - noise.dropout_prob=0.0,0.1,0.2,0.3,0.5
