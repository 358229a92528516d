# Paper settings (Sec. 4.1, App. B Tab. 6), VLGA-Large on nuScenes, joint stage: 30 epochs, lr 5e-5,
# L_act + 0.1 L_pmap, starting from the geometry stage's run; batch, precision, EMA as the geometry stage.
# Use: vlga fit --config configs/joint_stage.yaml --config configs/nuscenes/joint_large.yaml
model:
  policy: ../model/vlga_large.yaml
  optimizer: {lr: 5.0e-5, weight_decay: 1.0e-7, warmup_steps: 500}
  init_from: runs/nuscenes_geometry_large
data: ../data/nuscenes.yaml
checkpoint: {every_n_train_steps: 200}   # last.ckpt every 200 steps, at epoch ends and on SIGTERM
trainer:
  accelerator: gpu
  devices: 8
  # FSDP2, one unit per expert block of each MoT layer, frozen rest replicated (vlga.sharding); last.ckpt a directory of per-rank shards
  strategy: {class_path: vlga.training.strategy.ShardedStrategy}
  precision: bf16-mixed
  max_epochs: 30
  accumulate_grad_batches: 16
  log_every_n_steps: 50
  logger:
    class_path: lightning.pytorch.loggers.CSVLogger
    init_args: {save_dir: runs, name: nuscenes_joint_large}
