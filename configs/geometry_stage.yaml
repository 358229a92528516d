# Stage 1, geometry (paper Sec. 3.5, App. B): only the geometric parts train — the geometry expert, its
# projector and the pointmap decoder — on L_pmap at weight 1. A does not run (no active loss needs it);
# U and P run frozen, without autograd, as a K/V prefix.
# Defaults: the tiny model on the embedded synthetic data (CPU, a few minutes).
# Paper settings on nuScenes: add `--config configs/nuscenes/geometry_base.yaml` (or _large).
seed_everything: 0
model:
  policy: model/tiny.yaml
  stage:
    loss_weights:
      geometry.pointmap: 1.0
    trainable: ["geometry.*"]      # the backbone is a declared frozen part and never trains
  optimizer:
    lr: 1.0e-3
    weight_decay: 1.0e-7
    warmup_steps: 20
data: data/demo.yaml
# last.ckpt every N optimizer steps, at each epoch's end and on SIGTERM: `--ckpt_path last` resumes mid-epoch.
checkpoint:
  every_n_train_steps: 20
trainer:
  accelerator: auto
  devices: 1
  precision: 32-true
  max_epochs: 1
  log_every_n_steps: 10
  logger:
    class_path: lightning.pytorch.loggers.CSVLogger
    init_args: {save_dir: runs, name: geometry_stage}
