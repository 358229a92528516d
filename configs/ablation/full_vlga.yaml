# Ablation (paper Tab. 5, row 3): full VLGA — geometry expert plus pointmap supervision (L_act + 0.1 L_pmap),
# starting from the geometry stage. Use: vlga fit --config configs/joint_stage.yaml --config configs/ablation/full_vlga.yaml
model:
  stage:
    loss_weights: {action.flow: 1.0, geometry.pointmap: 0.1}
    trainable: ["geometry.*", "action.*"]
  init_from: runs/geometry_stage
trainer:
  logger:
    class_path: lightning.pytorch.loggers.CSVLogger
    init_args: {save_dir: runs, name: ablation_full_vlga}
