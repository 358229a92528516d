# Ablation (paper Tab. 5, row 2): the geometry expert without pointmap supervision. G and A train on the
# flow-matching loss alone; with no L_pmap there is no geometry stage to start from.
# Use: vlga fit --config configs/joint_stage.yaml --config configs/ablation/geometry_no_pointmap.yaml
model:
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
    init_args: {save_dir: runs, name: ablation_geometry_no_pointmap}
