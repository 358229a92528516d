# DVGT-2 geometry backbone as published (wzzheng/DVGT@51cf3f6; encoder = DINOv3 ViT-L/16, LVD1689M).
# Maps 1:1 onto vlga.backbones.dvgt2.DVGT2Config; equals DVGT2Config.preset("full").
embed_dim: 1024
depth: 24
num_heads: 16
mlp_ratio: 4.0
patch_size: 16
num_register_tokens: 4
num_ego_tokens: 9
feature_layers: [-1]
rope_sections: [12, 10, 10]
rope_base: 1000.0
causal_time: true
layerscale_init: 0.01
encoder_layerscale_init: 1.0e-5
encoder:
  depth: 24
  num_heads: 16
  mlp_ratio: 4.0
  num_storage_tokens: 4
  rope_base: 100.0
  norm_eps: 1.0e-5
image_mean: [0.485, 0.456, 0.406]
image_std: [0.229, 0.224, 0.225]
