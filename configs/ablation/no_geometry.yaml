# Ablation (paper Tab. 5, row 1): no geometry stream. G is left out of the model and of A's view; only A
# trains, by flow matching. Use: vlga fit --config configs/joint_stage.yaml --config configs/ablation/no_geometry.yaml
model:
  drop_experts: [geometry]
  loss_weights: {action.flow: 1.0}
  init_from: null
trainer:
  logger:
    class_path: lightning.pytorch.loggers.CSVLogger
    init_args: {save_dir: runs, name: ablation_no_geometry}
  callbacks:
    - class_path: vlga.training.StageFreezing
      init_args:
        trainable: ["action.*"]
    - class_path: vlga.training.EMA
      init_args: {momentum: 2.0e-4, warmup_steps: 2000}
    - class_path: lightning.pytorch.callbacks.ModelCheckpoint
      init_args: {save_last: true, filename: "{epoch}-{step}"}
