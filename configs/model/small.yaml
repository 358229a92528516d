# Small VLGA for CPU benchmarks (benchmarks/mot_planning.py): 8 MoT layers, U and G 256 wide (FFN 768), P and
# A 128 wide, 4 query / 2 KV heads of 16; the tiny Qwen3-VL vision tower and tiny DVGT-2 as feature sources.
# Deep enough that the MoT layers, not the fixed-cost backbones, dominate as they do at paper size. P and A are
# VLGA's (UniDriveVLA's): P's sparse front end is tiny.yaml's (over U's two raw vision levels, 32 wide; one
# decoder layer before and one after the MoT), and P's ego read-out and A's status token hold 9 entries as
# there. The MoT takes its RoPE from U. Maps 1:1 onto vlga.policy.PolicyConfig.
mot:
  attention_backend: sdpa
planner: action
experts:
  understanding:
    type: understanding
    config:
      preset: qwen3_vl_tiny
      hidden_size: 256
      intermediate_size: 768
      num_layers: 8
      vision: {out_hidden_size: 256}
  perception:
    type: perception
    config:
      hidden_size: 128
      intermediate_size: 256
      num_layers: 8
      num_heads: 4
      num_kv_heads: 2
      head_dim: 16
      sees: [understanding]
      front_end: {embed_dims: 32, num_groups: 4, vision_dim: 32, num_levels: 2, num_det: 16, num_map: 8,
                  num_occ: 16, map_points: 5, num_layers: 2, num_stage1_layers: 1, status_dims: 9}
  geometry:
    type: geometry
    config:
      hidden_size: 256
      intermediate_size: 768
      num_layers: 8
      num_heads: 4
      num_kv_heads: 2
      head_dim: 16
      sees: [understanding, perception]
      backbone: {type: dvgt2, config: {preset: tiny}}
      unshuffle: 2
      decoder: {num_layers: 2, num_heads: 4, ffn_ratio: 4, head_hidden_size: 64}
  action:
    type: action
    config:
      hidden_size: 128
      intermediate_size: 256
      num_layers: 8
      num_heads: 4
      num_kv_heads: 2
      head_dim: 16
      sees: [understanding, perception, geometry]
      num_sample_steps: 10
      status_dims: 9
