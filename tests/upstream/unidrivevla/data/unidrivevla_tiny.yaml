# The tiny UniDriveVLA of generate_goldens.py as a vlga model config (U, P, A; no G). The tests point the
# experts' checkpoints at `vlga convert-unidrivevla`'s output for the golden weights.
mot: {rope_theta: 5.0e+06, mrope_section: [24, 20, 20], attention_backend: sdpa}
planner: action
experts:
  understanding:
    type: understanding
    config:
      vocab_size: 1024
      hidden_size: 64
      intermediate_size: 128
      num_layers: 3
      num_heads: 2
      num_kv_heads: 1
      head_dim: 128
      tie_word_embeddings: true
      rope_theta: 5.0e+06
      mrope_section: [24, 20, 20]
      vision: {depth: 4, hidden_size: 24, intermediate_size: 48, num_heads: 2, out_hidden_size: 64,
               num_position_embeddings: 64, deepstack_visual_indexes: [0, 1, 2]}
  perception:
    type: perception
    config:
      hidden_size: 32
      intermediate_size: 64
      num_layers: 3
      num_heads: 2
      num_kv_heads: 1
      head_dim: 128
      sees: [understanding]
      occupancy_head: false
      front_end: {embed_dims: 16, num_groups: 2, vision_dim: 24, num_levels: 4, num_det: 12, num_map: 4,
                  num_occ: 625, map_points: 4, box_encoder_dims: [8, 2, 2, 4], num_layers: 6,
                  num_stage1_layers: 3}
  action:
    type: action
    config: {hidden_size: 32, intermediate_size: 64, num_layers: 3, num_heads: 2, num_kv_heads: 1, head_dim: 128,
             sees: [understanding, perception]}
