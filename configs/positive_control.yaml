# Overlay for any stage: the positive-control world (issue #29), where only geometry shows the hazard. Five in
# eight scenes hold unannotated debris (movable_object.debris, no detection class; random boxes 0.5-2.2 m wide,
# 0.4-1.6 m long, 0.5-1.4 m tall) whose lateral position decides: drive on, nudge within the lane, or halt a
# random gap behind it for good (debris_stop_or_go, debris_nudge). LiDAR and cameras see it; P's boxes, labels
# and occupancy never hold it. The planning collision metric counts it (data.collision_categories ->
# collision_occupancy); UniAD's occupancy, P's target, is unchanged. 48 scenes x 20 keyframes, the last 16 (320
# samples) the val split; each stage keeps its own batch size and epochs (an epoch: 640 train samples).
# Generated on first use into $VLGA_CACHE like the demo set (412 MB; 94 s on the shared 2-core CPU). In val: 8
# debris_stop_or_go (5 halting: 34 samples where driving on at the current speed hits the debris), 2 debris_nudge
# (both nudging), 2 each of curve_left, curve_right, follow. Held-out routes: vlga drive --world this file (the
# debris never moves: a route halting behind it ends blocked, one driving into it collides).
# Use: vlga ablate --seeds 3 --jobs 2 --config configs/positive_control.yaml
#        --rows no_geometry geometry_no_pointmap full_vlga privileged_geometry --out DIR
data:
  collision_categories: [movable_object.debris]
  synth:                      # vlga.data.synth.SynthConfig fields
    num_scenes: 48
    val_scenes: 16
    kinds: [debris_stop_or_go, curve_left, debris_stop_or_go, debris_nudge, debris_stop_or_go,
            debris_stop_or_go, debris_stop_or_go, follow, debris_stop_or_go, curve_right, debris_stop_or_go,
            debris_nudge, debris_stop_or_go, debris_stop_or_go, debris_stop_or_go, debris_stop_or_go]
    random_layout: true
