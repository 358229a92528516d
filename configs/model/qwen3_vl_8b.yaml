# Qwen/Qwen3-VL-8B-Instruct, the U expert of VLGA-Large.
# Maps 1:1 onto vlga.experts.understanding.UnderstandingConfig; equals QWEN3_VL_PRESETS["8b"].
vocab_size: 151936
num_kv_heads: 8
head_dim: 128
rms_norm_eps: 1.0e-06
rope_theta: 5.0e+06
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
