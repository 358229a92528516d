# The ablation's set (issue #14): the embedded world made geometry-sensitive, 56 scenes x 20 keyframes, the
# last 16 scenes (320 samples, every kind) the val split, so the ablation rows separate beyond sampling noise.
# All seven kinds (nudge / stop_or_go: a kerb car's lateral position decides nudging, halting or driving on),
# obstacle cars scaled 0.5-2x (apparent size does not encode distance), random distances, stop gaps and
# kerb cars. Generated on first use into $VLGA_CACHE like the demo set (483 MB): 2 min 54 s wall, 2 min 43 s
# CPU, under `nice -n 10` on the shared 2-core CPU (`uptime` load average 4.4 at the start, 3.8 at the end).
# In val: 3 nudge (2 nudging), 3 stop_or_go (2 halting), 2 of each other kind.
# Use: vlga fit --config configs/joint_stage.yaml --data configs/data/ablation.yaml
root: null
prepared_dir: null
synth:                        # vlga.data.synth.SynthConfig fields
  num_scenes: 56
  val_scenes: 16
  kinds: [curve_left, stop, curve_right, swerve, follow, nudge, stop_or_go]
  obstacle_scale: [0.5, 2.0]
  random_layout: true
image_size: [96, 192]         # H, W (native 224x400)
num_sweeps: 10
batch_size: 2
num_workers: 0
persistent_workers: false
pin_memory: false
max_boxes: 64
train_split: train
val_split: val
