# lightning.pytorch==2.6.6
seed_everything: 0
trainer:
  accelerator: auto
  strategy: auto
  devices: 1
  num_nodes: 1
  precision: 32-true
  logger: false
  callbacks: null
  fast_dev_run: false
  max_epochs: 4
  min_epochs: null
  max_steps: -1
  min_steps: null
  max_time: null
  limit_train_batches: null
  limit_val_batches: null
  limit_test_batches: null
  limit_predict_batches: null
  overfit_batches: 0.0
  val_check_interval: null
  check_val_every_n_epoch: 1
  num_sanity_val_steps: null
  log_every_n_steps: 10
  enable_checkpointing: null
  enable_progress_bar: false
  enable_model_summary: null
  accumulate_grad_batches: 1
  gradient_clip_val: null
  gradient_clip_algorithm: null
  deterministic: null
  benchmark: null
  inference_mode: true
  use_distributed_sampler: true
  profiler: null
  detect_anomaly: false
  barebones: false
  plugins: null
  sync_batchnorm: false
  reload_dataloaders_every_n_epochs: 0
  default_root_dir: null
  enable_autolog_hparams: true
  model_registry: null
model:
  policy:
    experts:
      understanding:
        type: understanding
        config:
          preset: qwen3_vl_tiny
      perception:
        type: unidrivevla_perception
        config:
          hidden_size: 32
          intermediate_size: 64
          num_layers: 2
          num_heads: 4
          num_kv_heads: 2
          head_dim: 16
          sees:
          - understanding
          front_end:
            embed_dims: 32
            num_groups: 4
            vision_dim: 32
            num_levels: 2
            num_det: 16
            num_map: 8
            num_occ: 16
            map_points: 5
            num_layers: 2
            num_stage1_layers: 1
      geometry:
        type: geometry
        config:
          hidden_size: 64
          intermediate_size: 128
          num_layers: 2
          num_heads: 4
          num_kv_heads: 2
          head_dim: 16
          sees:
          - understanding
          - perception
          backbone:
            type: dvgt2
            config:
              preset: tiny
          unshuffle: 2
          decoder:
            num_layers: 2
            num_heads: 4
            ffn_ratio: 4
            head_hidden_size: 64
      action:
        type: unidrivevla_action
        config:
          hidden_size: 32
          intermediate_size: 64
          num_layers: 2
          num_heads: 4
          num_kv_heads: 2
          head_dim: 16
          sees:
          - understanding
          - perception
          - geometry
          num_sample_steps: 10
    mot:
      rope_theta: null
      mrope_section: null
      attention_backend: sdpa
    planner: action
  stage:
    loss_weights:
      action.flow: 1.0
      geometry.pointmap: 0.1
    trainable:
    - geometry.*
    - action.*
    frozen: []
  optimizer:
    lr: 5.0e-05
    weight_decay: 1.0e-07
    betas:
    - 0.9
    - 0.999
    warmup_steps: 20
    min_lr_ratio: 0.01
  ema:
    momentum: 0.0002
    warmup_steps: 2000
  init_from: /work/wt/ablate/.cache/onerow/seed_0/geometry
  init_strict: true
  drop_experts: []
  eval_ego_sources: null
  report_dir: null
data:
  class_path: vlga.data.datamodule.NuScenesDataModule
  init_args:
    root: null
    version: v1.0-trainval
    prepared_dir: null
    image_size:
    - 96
    - 192
    num_sweeps: 10
    batch_size: 2
    num_workers: 0
    persistent_workers: false
    pin_memory: false
    max_boxes: 64
    train_split: train
    val_split: val
    cache_dir: null
    shuffle_seed: 0
checkpoint:
  every_n_train_steps: 20
  save_top_k: 0
  dirpath: null
optimizer: null
lr_scheduler: null
ckpt_path: /work/wt/ablate/.cache/onerow/seed_0/full_vlga/version_0/checkpoints/last.ckpt
verbose: true
weights_only: null
