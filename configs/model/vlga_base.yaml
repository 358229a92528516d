# VLGA-Base (paper Sec. 4.1, App. A): Qwen3-VL-2B as U; P and A as UniDriveVLA at 2B (1024 wide, FFN 2048);
# G, its projector and the pointmap decoder sized to d_VLM = 2048; DVGT-2 (full) as the geometry backbone.
# Weights are read from checkpoints/ in the layout README's "Using the real pretrained backbones" describes.
# Maps 1:1 onto vlga.policy.PolicyConfig. FlexAttention is the GPU backend; use sdpa on CPU.
mot:
  attention_backend: flex
planner: action
experts:
  understanding:
    type: understanding
    config:
      preset: qwen3_vl_2b
      checkpoint: checkpoints/Qwen3-VL-2B-Instruct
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
      num_agent_queries: 900
      num_map_queries: 100
      num_occupancy_queries: 625
      num_ego_queries: 1
      checkpoint: checkpoints/unidrivevla_base_perception.safetensors
      checkpoint_format: vlga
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
      num_sample_steps: 10
      gradient_checkpointing: true
