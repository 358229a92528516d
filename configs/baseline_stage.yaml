# Baseline stage, for users without a UniDriveVLA checkpoint: train the perception and action experts
# (perception losses + flow matching) over the frozen VLM, with no geometry stream — the paper's
# "Baseline (no geometry stream)" row, and the starting point whose P and A the geometry stage inherits.
# Defaults: the tiny model on the embedded synthetic data.
seed_everything: 0
model:
  policy: model/tiny.yaml
  drop_experts: [geometry]
  stage:
    loss_weights:
      perception.detection: 1.0
      perception.occupancy: 1.0
      perception.ego_status: 1.0
      action.flow: 1.0
    # The map head is left out: neither nuScenes targets nor the demo carry map polylines, and a trainable
    # head without a loss stalls DDP. With map labels, add "perception.map_head.*" and perception.map: 1.0.
    trainable: ["perception.layers.*", "perception.norm.*", "perception.queries", "perception.detection_head.*",
                "perception.occupancy_head.*", "perception.ego_status_head.*", "action.*"]
  optimizer:
    lr: 1.0e-4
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
  max_epochs: 4
  log_every_n_steps: 10
  logger:
    class_path: lightning.pytorch.loggers.CSVLogger
    init_args: {save_dir: runs, name: baseline_stage}
