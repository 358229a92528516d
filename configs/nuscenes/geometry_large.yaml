# Paper settings (Sec. 4.1, App. B Tab. 6), VLGA-Large on nuScenes, geometry stage: 10 epochs, lr 1e-4,
# AdamW wd 1e-7, effective batch 128 = 8 GPUs x 1 sample x 16 accumulation, bf16-mixed, FSDP2 per MoT-layer expert block, EMA 2e-4 / 2000.
# Use: vlga fit --config configs/geometry_stage.yaml --config configs/nuscenes/geometry_large.yaml
model:
  policy: ../model/vlga_large.yaml
  optimizer: {lr: 1.0e-4, weight_decay: 1.0e-7, warmup_steps: 500}
data: ../data/nuscenes.yaml
checkpoint: {every_n_train_steps: 200}   # last.ckpt every 200 steps, at epoch ends and on SIGTERM
trainer:
  accelerator: gpu
  devices: 8
  # FSDP2, one unit per expert block of each MoT layer, frozen rest replicated (vlga.sharding); last.ckpt a directory of per-rank shards
  strategy: {class_path: vlga.training.strategy.ShardedStrategy}
  precision: bf16-mixed
  max_epochs: 10
  accumulate_grad_batches: 16
  log_every_n_steps: 50
  logger:
    class_path: lightning.pytorch.loggers.CSVLogger
    init_args: {save_dir: runs, name: nuscenes_geometry_large}
