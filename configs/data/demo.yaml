# Embedded synthetic demo set (23 scenes x 20 keyframes, nuScenes format), generated on first use into
# $VLGA_CACHE (default ~/.cache/vlga). Init args of vlga.data.datamodule.NuScenesDataModule.
root: null                    # null -> the demo set; scenes synth-0000..0020 train, 0021..0022 val
prepared_dir: null            # samples are prepared on the fly and cached
image_size: [96, 192]         # H, W (native 224x400)
num_sweeps: 10
batch_size: 2
num_workers: 0
persistent_workers: false
pin_memory: false
max_boxes: 64
train_split: train
val_split: val
