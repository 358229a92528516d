"""Data layer: nuScenes-format reading, per-sample targets, prepared storage, synthetic demo set, loaders."""
