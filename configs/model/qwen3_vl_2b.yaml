# Qwen/Qwen3-VL-2B-Instruct, the U expert of VLGA-Base.
# Maps 1:1 onto vlga.experts.understanding.UnderstandingConfig; equals QWEN3_VL_PRESETS["2b"].
vocab_size: 151936
num_kv_heads: 8
head_dim: 128
rms_norm_eps: 1.0e-06
rope_theta: 5.0e+06
mrope_section: [24, 20, 20]
hidden_size: 2048
intermediate_size: 6144
num_layers: 28
num_heads: 16
tie_word_embeddings: true
vision:
  num_heads: 16
  patch_size: 16
  temporal_patch_size: 2
  spatial_merge_size: 2
  num_position_embeddings: 2304
  hidden_act: gelu_pytorch_tanh
  image_mean: [0.5, 0.5, 0.5]
  image_std: [0.5, 0.5, 0.5]
  depth: 24
  hidden_size: 1024
  intermediate_size: 4096
  out_hidden_size: 2048
  deepstack_visual_indexes: [5, 11, 17]
