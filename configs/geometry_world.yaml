# Overlay for any stage: the embedded world made geometry-sensitive (issue #14), 56 scenes x 20 keyframes, the
# last 16 scenes (320 samples, every kind) the val split, so ablation rows separate beyond sampling noise. All
# seven kinds (nudge / stop_or_go: a kerb car's lateral position decides nudging, halting or driving on),
# obstacle cars scaled 0.5-2x (apparent size does not encode distance), random distances, stop gaps and kerb
# cars. Each stage keeps its own batch size and epochs: an epoch here has 800 train samples, 40 train scenes.
# Generated on first use into $VLGA_CACHE like the demo set (483 MB; 61 s on a quiet 2-core CPU).
# In val: 3 nudge (2 nudging), 3 stop_or_go (2 halting), 2 of each other kind.
# Use: vlga fit --config configs/joint_stage.yaml --config configs/geometry_world.yaml
#      vlga ablate --seeds 3 --out runs/ablation_world --config configs/geometry_world.yaml
data:
  synth:                      # vlga.data.synth.SynthConfig fields
    num_scenes: 56
    val_scenes: 16
    kinds: [curve_left, stop, curve_right, swerve, follow, nudge, stop_or_go]
    obstacle_scale: [0.5, 2.0]
    random_layout: true
