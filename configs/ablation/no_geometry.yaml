# Ablation (paper Tab. 5, row 1): no geometry stream. G is left out of the model and of A's view; only A
# trains, by flow matching. Use: vlga fit --config configs/joint_stage.yaml --config configs/ablation/no_geometry.yaml
model:
  drop_experts: [geometry]
  stage:
    loss_weights: {action.flow: 1.0}
    trainable: ["action.*"]
  init_from: null
trainer:
  logger:
    class_path: lightning.pytorch.loggers.CSVLogger
    init_args: {save_dir: runs, name: ablation_no_geometry}
