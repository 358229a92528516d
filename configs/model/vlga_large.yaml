# VLGA-Large: U, P and A as UniDriveVLA-Large (nuScenes): its Qwen3-VL-8B (36 layers, 4096 wide, 32 q / 8 kv
# heads x 128), P and A 4096 wide, FFN 2048, P's front end over the 1152-wide vision tower; G sized to
# d_VLM = 4096. U, P and A from `vlga convert-unidrivevla ... --out checkpoints/unidrivevla_large`.
# Maps 1:1 onto vlga.policy.PolicyConfig.
mot:
  rope_theta: 5000000.0
  mrope_section: [24, 20, 20]
  attention_backend: flex
planner: action
experts:
  understanding:
    type: understanding
    config:
      vocab_size: 151675  # Qwen3-VL's 151669 tokens + UniDriveVLA's 6 view tokens
      num_kv_heads: 8
      head_dim: 128
      rms_norm_eps: 1.0e-06
      rope_theta: 5000000.0
      mrope_section: [24, 20, 20]
      hidden_size: 4096
      intermediate_size: 12288
      num_layers: 36
      num_heads: 32
      tie_word_embeddings: false
      vision:
        num_heads: 16
        patch_size: 16
        temporal_patch_size: 2
        spatial_merge_size: 2
        num_position_embeddings: 2304
        hidden_act: gelu_pytorch_tanh
        image_mean: [0.5, 0.5, 0.5]
        image_std: [0.5, 0.5, 0.5]
        depth: 27
        hidden_size: 1152
        intermediate_size: 4304
        out_hidden_size: 4096
        deepstack_visual_indexes: [8, 16, 24]
      checkpoint: checkpoints/unidrivevla_large/understanding
      gradient_checkpointing: true
  perception:
    type: unidrivevla_perception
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
      backbone_preset: full
      backbone_checkpoint: checkpoints/dvgt2.pt
      unshuffle: 2
      decoder: {num_layers: 5, num_heads: 8, ffn_ratio: 4, head_hidden_size: 256}
      supervision_stride: 1
      gradient_checkpointing: true
  action:
    type: unidrivevla_action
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
