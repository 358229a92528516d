# VLGA-Base (paper Sec. 4.1, App. A): U, P and A as UniDriveVLA-Base (nuScenes): its driving-tuned Qwen3-VL-2B,
# its perception expert (sparse front end + 1024-wide MoT layers, FFN 2048) and its action expert; G, its
# projector and the pointmap decoder sized to d_VLM = 2048; DVGT-2 (full) as the geometry backbone. U, P and A
# are read from `vlga convert-unidrivevla`'s output (checkpoints/unidrivevla_base/), DVGT-2 from checkpoints/,
# as README's "Using the real pretrained backbones" describes.
# Maps 1:1 onto vlga.policy.PolicyConfig. FlexAttention is the GPU backend; use sdpa on CPU.
mot:
  attention_backend: flex
planner: action
experts:
  understanding:
    type: understanding
    config:
      preset: qwen3_vl_2b
      vocab_size: 151675  # Qwen3-VL's 151669 tokens + UniDriveVLA's 6 view tokens
      checkpoint: checkpoints/unidrivevla_base/understanding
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
      front_end:
        embed_dims: 256
        num_groups: 8
        vision_dim: 1024
        num_levels: 4
        num_det: 900
        num_map: 100
        num_occ: 625
        map_points: 20
        box_encoder_dims: [128, 32, 32, 64]
        num_layers: 6
        num_stage1_layers: 3
      checkpoint: checkpoints/unidrivevla_base/perception.safetensors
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
      checkpoint: checkpoints/unidrivevla_base/action.safetensors
      gradient_checkpointing: true
