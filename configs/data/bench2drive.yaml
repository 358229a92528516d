# Bench2Drive: the data block for `vlga fit` (see configs/bench2drive/*.yaml for the stage overlays).
# Stage schedule on Bench2Drive (paper Tab. 6): 3 epochs in the geometry stage, 7 in the joint stage.
class_path: vlga.data.bench2drive.datamodule.Bench2DriveDataModule
init_args:
  root: data/bench2drive
  # Bench2DriveZoo's data/splits/bench2drive_base_train_val_split.json, copied into root (a relative path is
  # relative to root). It lists the 50 val routes; train is every other route folder under root, as the zoo.
  split_file: bench2drive_base_train_val_split.json
  train_split: train
  val_split: val
  image_size: [544, 960]        # H, W: 1600x900 -> 960x544 with per-axis intrinsics scaling
  lidar_sweeps: 0               # extra past sweeps in the GT pointmap; Bench2Drive sweeps are full 360 deg at 10 Hz
  max_box_distance_m: 75.0      # Bench2Drive converter's box range
  box_visibility: true          # drop boxes the depth cameras do not see (the zoo's filter; reads camera/depth_*)
  sample_stride: 1              # every recorded frame (10 Hz) is a sample
  frame_rate_hz: 10.0
  batch_size: 1
  num_workers: 8
  persistent_workers: true
  pin_memory: true
