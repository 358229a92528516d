# Ablation oracle (not a paper row; issue #14): geometry_no_pointmap with G fed the GT LiDAR pointmap instead of
# DVGT-2 features (vlga.experts.privileged_geometry): whether A can use exact metric layout at all. Reads
# supervision at test time, so it scores an upper bound, never a deployable policy. Starts from the baseline.
# Use: vlga ablate --rows no_geometry privileged_geometry ...
model:
  policy: ../model/tiny_privileged_geometry.yaml
  stage:
    loss_weights: {action.flow: 1.0, geometry.pointmap: 0.0}
    trainable: ["geometry.*", "action.*"]
    # G trains only through the keys and values A attends to: its read-out side (the last layer past attention,
    # the final norm, the pointmap decoder) gets no gradient without L_pmap and stays frozen (DDP needs a
    # gradient for every trainable parameter).
    frozen_readouts: [geometry]
  init_from: null
trainer:
  logger:
    class_path: lightning.pytorch.loggers.CSVLogger
    init_args: {save_dir: runs, name: ablation_privileged_geometry}
