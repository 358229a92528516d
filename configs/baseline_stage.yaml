# Baseline stage, for users without a UniDriveVLA checkpoint: train the perception expert (its sparse front
# end and MoT layers) and the action expert (perception losses + flow matching) over the frozen VLM, with no
# geometry stream — the paper's "Baseline (no geometry stream)" row, and the starting point whose P and A
# the geometry stage inherits (--config configs/from_baseline.yaml).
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
    trainable: ["perception.*", "action.*"]
    # Left frozen: parts no loss reaches on this data. The demo (like nuScenes' targets here) carries no map
    # polylines, motion labels or box-quality targets, so the map class heads, the last layer's map branch,
    # the motion heads and the quality heads get no gradient; the ego box's key points fall outside every
    # camera, so the ego aggregation samples nothing. A trainable parameter without a gradient stalls DDP.
    # With map labels, drop the map entries and add perception.map: 1.0.
    frozen: ["perception.front_end.decoder.layers.*.map_refine.cls_layers.*",
             "perception.front_end.decoder.layers.1.map_aggregation.*",
             "perception.front_end.decoder.layers.1.map_refine.*",
             "perception.front_end.decoder.layers.*.det_refine.quality_layers.*",
             "perception.front_end.decoder.layers.*.ego_aggregation.*",
             "perception.front_end.decoder.motion_refine.*", "perception.front_end.motion_down.*"]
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
    init_args: {save_dir: runs, name: baseline_stage}
