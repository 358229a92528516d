# nuScenes: init args of vlga.data.datamodule.NuScenesDataModule (use as `--data configs/data/nuscenes.yaml`).
# Prepare once with `vlga prepare --root data/nuscenes --version v1.0-trainval --out data/nuscenes_prepared
# --workers 8`; without prepared_dir samples are built from the raw tables on first use and cached.
root: data/nuscenes
version: v1.0-trainval
prepared_dir: data/nuscenes_prepared
image_size: [544, 960]        # H, W: 1600x900 -> 960x544 with per-axis intrinsics scaling
num_sweeps: 10                # previous LiDAR sweeps accumulated into the GT pointmap (plus the keyframe)
batch_size: 1
num_workers: 8
persistent_workers: true
pin_memory: true
max_boxes: 300                # nearest agents kept per sample
train_split: train
val_split: val
