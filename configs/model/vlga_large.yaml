# VLGA-Large: U, P and A as UniDriveVLA-Large (nuScenes): its Qwen3-VL-8B (36 layers, 4096 wide, 32 q / 8 kv
# heads x 128), P and A 4096 wide, FFN 2048, P's front end over the 1152-wide vision tower; G sized to
# d_VLM = 4096. U, P and A from `vlga convert-unidrivevla ... --out checkpoints/unidrivevla_large`.
# Maps 1:1 onto vlga.policy.PolicyConfig.
mot:
  attention_backend: flex
planner: action
experts:
  understanding:
    type: understanding
    config:
      preset: qwen3_vl_8b
      vocab_size: 151675  # Qwen3-VL's 151669 tokens + UniDriveVLA's 6 view tokens
      checkpoint: checkpoints/unidrivevla_large/understanding
      gradient_checkpointing: true
  perception:
    type: perception
    config:
      hidden_size: 4096
      intermediate_size: 2048
      num_layers: 36
      num_heads: 32
      num_kv_heads: 8
      head_dim: 128
      sees: [understanding]
      occupancy_head: false
      front_end:
        embed_dims: 256
        num_groups: 8
        vision_dim: 1152
        num_levels: 4
        num_det: 900
        num_map: 100
        num_occ: 625
        map_points: 20
        box_encoder_dims: [128, 32, 32, 64]
        num_layers: 6
        num_stage1_layers: 3
      checkpoint: checkpoints/unidrivevla_large/perception.safetensors
      gradient_checkpointing: true
  geometry:
    type: geometry
    config:
      hidden_size: 4096
      intermediate_size: 12288
      num_layers: 36
      num_heads: 32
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
      hidden_size: 4096
      intermediate_size: 2048
      num_layers: 36
      num_heads: 32
      num_kv_heads: 8
      head_dim: 128
      sees: [understanding, perception, geometry]
      num_sample_steps: 10
      checkpoint: checkpoints/unidrivevla_large/action.safetensors
      gradient_checkpointing: true
