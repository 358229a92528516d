# Tiny VLGA for CPU demos and tests: every expert 2 layers, 4 query / 2 KV heads of 16. U is a random tiny
# Qwen3-VL (preset qwen3_vl_tiny) with the generated demo tokenizer; P and A are UniDriveVLA's (sparse front
# end over U's raw vision levels, one decoder layer before and one after the MoT); G reads the tiny DVGT-2.
# The MoT takes its RoPE from U. P's ego read-out and A's status token hold 9 entries of UniDriveVLA's ego status
# (acceleration, rotation rate, velocity). Maps 1:1 onto vlga.policy.PolicyConfig.
mot:
  attention_backend: sdpa
planner: action
experts:
  understanding:
    type: understanding
    # history_layout batch (here and in A): the demo is trained from scratch on the batch's past (-2.0 ...
    # -0.5 s); converted UniDriveVLA weights take the default, UniDriveVLA's -1.5 ... 0 s.
    config: {preset: qwen3_vl_tiny, history_layout: batch}
  perception:
    type: perception
    config: {hidden_size: 32, intermediate_size: 64, num_layers: 2, num_heads: 4, num_kv_heads: 2, head_dim: 16,
             sees: [understanding],
             # U's vision tower is 32 wide with one DeepStack index: two raw levels. 5-point map polylines (20
             # in UniDriveVLA) keep the map branch's 5 × 5 heights × 3 key points cheap on a CPU.
             front_end: {embed_dims: 32, num_groups: 4, vision_dim: 32, num_levels: 2, num_det: 16, num_map: 8,
                         num_occ: 16, map_points: 5, num_layers: 2, num_stage1_layers: 1,
                         status_dims: 9}}
  geometry:
    type: geometry
    config: {hidden_size: 64, intermediate_size: 128, num_layers: 2, num_heads: 4, num_kv_heads: 2, head_dim: 16,
             sees: [understanding, perception], backbone: {type: dvgt2, config: {preset: tiny}}, unshuffle: 2,
             decoder: {num_layers: 2, num_heads: 4, ffn_ratio: 4, head_hidden_size: 64}}
  action:
    type: action
    config: {hidden_size: 32, intermediate_size: 64, num_layers: 2, num_heads: 4, num_kv_heads: 2, head_dim: 16,
             sees: [understanding, perception, geometry], num_sample_steps: 10,
             # 9: UniDriveVLA's status with the ego velocity (its nuScenes configs take 6 and leave the speed to
             # the past trajectory, which its trained VLM reads from the prompt; this random U cannot).
             status_dims: 9, history_layout: batch}
