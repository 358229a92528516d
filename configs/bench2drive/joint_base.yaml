# Paper settings (Sec. 4.1, App. B Tab. 6), VLGA-Base on Bench2Drive, joint stage: 7 epochs, lr 5.0e-5, effective
# batch 128 = 8 GPUs x 1 x 16 accumulation, bf16-mixed, DDP, EMA 2e-4 / 2000.
# Use: vlga fit --config configs/joint_stage.yaml --config configs/bench2drive/joint_base.yaml
model:
  policy: ../model/vlga_base_b2d.yaml
  optimizer: {lr: 5.0e-5, weight_decay: 1.0e-7, warmup_steps: 500}
  init_from: runs/bench2drive_geometry_base
data: ../data/bench2drive.yaml
trainer:
  accelerator: gpu
  devices: 8
  strategy: ddp
  precision: bf16-mixed
  max_epochs: 7
  accumulate_grad_batches: 16
  log_every_n_steps: 50
  logger:
    class_path: lightning.pytorch.loggers.CSVLogger
    init_args: {save_dir: runs, name: bench2drive_joint_base}
