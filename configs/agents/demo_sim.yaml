# VLGAAgent for `vlga drive` on the embedded synthetic world: the policy the README demo chain trains
# (`vlga fit` geometry then joint stage), seeing the world through the demo data's own rig, image size and
# JPEG quality. Relative paths are relative to this file; run directories resolve to their newest last.ckpt.
checkpoint: ../../runs/joint_stage
rig: synth
image_size: [96, 192]
jpeg_quality: 90
ego_status_source: sensors
dtype: float32                # bfloat16 autocast plans about 2x slower on a CPU without native bf16 (measured)
device: cpu
