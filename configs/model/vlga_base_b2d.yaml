# VLGA-Base on Bench2Drive: as vlga_base.yaml, with U, P and A from UniDriveVLA's Bench2Drive-Base release
# (configs/unidrivevla_b2d_stage2_unified_2b.py): 9 agent / 4 map classes, no occupancy queries, the
# Bench2Drive ego box (4.89 x 1.84 x 1.49 m) sampled at its front face plus 12 learned points, 6-step motion;
# A without a history token, conditioned on the 6-way route command, with Bench2Drive's delta statistics;
# P and A read and predict Bench2Drive's ego status (speed, planar accel, roll/pitch rates, last steer).
# Read from `vlga convert-unidrivevla ... --model configs/model/vlga_base_b2d.yaml --out
# checkpoints/unidrivevla_b2d_base`. Maps 1:1 onto vlga.policy.PolicyConfig.
mot:
  attention_backend: flex
planner: action
experts:
  understanding:
    type: understanding
    config:
      preset: qwen3_vl_2b
      vocab_size: 151675  # Qwen3-VL's 151669 tokens + UniDriveVLA's 6 view tokens
      checkpoint: checkpoints/unidrivevla_b2d_base/understanding
      gradient_checkpointing: true
  perception:
    type: perception
    config:
      hidden_size: 1024
      intermediate_size: 2048
      num_layers: 28
      num_heads: 16
      num_kv_heads: 8
      head_dim: 128
      sees: [understanding]
      occupancy_head: false
      status_layout: bench2drive
      front_end:
        embed_dims: 256
        num_groups: 8
        vision_dim: 1024
        num_levels: 4
        num_det: 900
        num_map: 100
        num_occ: 0
        num_classes: 9
        num_map_classes: 4
        map_points: 20
        box_encoder_dims: [128, 32, 32, 64]
        num_layers: 6
        num_stage1_layers: 3
        ego_fixed_points: [[0.45, 0.0, 0.0]]
        ego_learnable_points: 12
        ego_anchor: [0.0, 0.5, -1.095, 1.58719, 0.60977, 0.39878, 1.0, 0.0, 0.0, 0.0, 0.0]
        motion_steps: 6
      checkpoint: checkpoints/unidrivevla_b2d_base/perception.safetensors
      gradient_checkpointing: true
  geometry:
    type: geometry
    config:
      hidden_size: 2048
      intermediate_size: 6144
      num_layers: 28
      num_heads: 16
      num_kv_heads: 8
      head_dim: 128
      sees: [understanding, perception]
      backbone: {type: dvgt2, config: {preset: full}, weights: checkpoints/dvgt2.pt}
      unshuffle: 2
      decoder: {num_layers: 5, num_heads: 8, ffn_ratio: 4, head_hidden_size: 256}
      supervision_stride: 1
      gradient_checkpointing: true
  action:
    type: action
    config:
      hidden_size: 1024
      intermediate_size: 2048
      num_layers: 28
      num_heads: 16
      num_kv_heads: 8
      head_dim: 128
      sees: [understanding, perception, geometry]
      history_token: false
      command_key: command_b2d
      num_commands: 6
      delta_mean: [-0.0222, 2.0249]
      delta_std: [0.6720, 1.8586]
      status_layout: bench2drive
      num_sample_steps: 10
      checkpoint: checkpoints/unidrivevla_b2d_base/action.safetensors
      gradient_checkpointing: true
