# Tiny random Qwen3-VL for CPU demos and tests (pairs with the generated demo tokenizer).
# Maps 1:1 onto vlga.experts.understanding.UnderstandingConfig; equals QWEN3_VL_PRESETS["tiny"].
vocab_size: 1024
hidden_size: 64
intermediate_size: 128
num_layers: 2
num_heads: 4
num_kv_heads: 2
head_dim: 16
tie_word_embeddings: true
rope_theta: 5.0e+06
mrope_section: [4, 2, 2]
vision:
  depth: 2
  hidden_size: 32
  intermediate_size: 64
  num_heads: 2
  out_hidden_size: 64
  num_position_embeddings: 64
  deepstack_visual_indexes: [0]
