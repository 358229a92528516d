# VLGA-Large: Qwen3-VL-8B as U (36 layers, 4096 wide, 32 q / 8 kv heads x 128); P and A 4096 wide, FFN 2048;
# G sized to d_VLM = 4096. Same checkpoint layout as vlga_base.yaml. Maps 1:1 onto vlga.policy.PolicyConfig.
mot:
  attention_backend: flex
planner: action
experts:
  understanding:
    type: understanding
    config:
      preset: qwen3_vl_8b
      checkpoint: checkpoints/Qwen3-VL-8B-Instruct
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
      num_agent_queries: 900
      num_map_queries: 100
      num_occupancy_queries: 625
      num_ego_queries: 1
      checkpoint: checkpoints/unidrivevla_large_perception.safetensors
      checkpoint_format: vlga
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
      gradient_checkpointing: true
