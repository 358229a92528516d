# Stage 2, joint (paper Sec. 3.5, App. B): the action expert is unfrozen and trained by flow matching;
# L_pmap stays at weight 0.1. Starts from the geometry stage's output (model.init_from: that run's directory,
# whose newest last.ckpt is used; or any .ckpt / exported .safetensors).
# Defaults: the tiny model on the embedded synthetic data; its schedule (batches of 4, lr 2e-3 cosine, 6 epochs =
# 630 steps) is sized for that model on a CPU: the paper's (lr 5e-5) is in the overlays below.
# Paper settings on nuScenes: add `--config configs/nuscenes/joint_base.yaml` (or _large).
seed_everything: 0
model:
  policy: model/tiny.yaml
  stage:
    loss_weights:
      action.flow: 1.0
      geometry.pointmap: 0.1
    trainable: ["geometry.*", "action.*"]
  optimizer:
    lr: 2.0e-3
    weight_decay: 1.0e-7
    warmup_steps: 20
  init_from: runs/geometry_stage
# The embedded demo set (data/demo.yaml's settings are NuScenesDataModule's defaults) in batches of 4.
data:
  batch_size: 4
# last.ckpt every N optimizer steps, at each epoch's end and on SIGTERM: `--ckpt_path last` resumes mid-epoch.
checkpoint:
  every_n_train_steps: 20
trainer:
  accelerator: auto
  devices: 1
  precision: 32-true
  max_epochs: 6
  log_every_n_steps: 10
  logger:
    class_path: lightning.pytorch.loggers.CSVLogger
    init_args: {save_dir: runs, name: joint_stage}
