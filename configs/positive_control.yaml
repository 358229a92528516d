# Overlay for any stage: the positive-control world (issue #29), whose hazard P has no target for (the cameras
# show it too: benchmarks/RESULTS.md probes it from U's and P's tokens as well as G's). 15 in 16 scenes hold
# unannotated debris (movable_object.debris, no detection class; random boxes 0.5-2.2 m wide,
# 0.4-1.6 m long, 0.5-1.4 m tall) whose lateral position decides: drive on, nudge within the lane, or halt
# 0.5-2 m behind it for good (debris_stop_or_go, debris_nudge). The halt is a late emergency stop
# (6 m/s^2, world.DEBRIS_BRAKE_MPS2), so the ego status shows it only in its last 0.8-1.4 s, and the debris is
# placed by time: the braking starts 3-3.5 s before a scene's last keyframe, so every keyframe before it has
# its whole 3 s future in the scene. LiDAR and cameras see the debris; P's boxes, labels and occupancy never
# hold it. The planning collision metric counts it (data.collision_categories -> collision_occupancy);
# UniAD's occupancy, P's target, is unchanged. 112 scenes x 12 keyframes (5.5 s), the last 32 (384 samples,
# two cycles through the 16 kinds) the val split; each stage keeps its own batch size and epochs (an epoch:
# 960 train samples). Generated on first use into $VLGA_CACHE like the demo set (596 MB). In val: 26
# debris_stop_or_go (10 halting), 4 debris_nudge, 2 follow; 56 val samples are hazards (driving on at the
# current speed hits the debris), 35 of them before the ego status brakes (train: 175 and 112 of 960).
# Held-out routes: vlga drive --world this file (the debris never moves: a route halting behind it ends
# blocked, one driving into it collides).
# Use: vlga ablate --seeds 3 --jobs 2 --config configs/positive_control.yaml
#        --rows no_geometry geometry_no_pointmap full_vlga privileged_geometry --out DIR
data:
  collision_categories: [movable_object.debris]
  synth:                      # vlga.data.synth.SynthConfig fields
    num_scenes: 112
    val_scenes: 32
    keyframes_per_scene: 12
    kinds: [debris_stop_or_go, debris_stop_or_go, debris_stop_or_go, debris_nudge, debris_stop_or_go,
            debris_stop_or_go, debris_stop_or_go, follow, debris_stop_or_go, debris_stop_or_go, debris_stop_or_go,
            debris_nudge, debris_stop_or_go, debris_stop_or_go, debris_stop_or_go, debris_stop_or_go]
    random_layout: true
