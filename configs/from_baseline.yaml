# Overlay for users without UniDriveVLA's weights: start a stage from the baseline stage's run, whose P and A
# (trained there) the stage inherits; G, absent from that run, starts fresh (init_strict false allows exactly
# that: missing keys, never mis-shaped ones).
# Use: vlga fit --config configs/geometry_stage.yaml --config configs/from_baseline.yaml
model:
  init_from: runs/baseline_stage
  init_strict: false
