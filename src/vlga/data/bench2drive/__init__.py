"""Bench2Drive reader: per-route CARLA recordings mapped onto the vlga batch format (docs/batch_format.md)."""

from vlga.data.bench2drive.dataset import Bench2DriveDataset, Bench2DriveDatasetConfig

__all__ = ["Bench2DriveDataset", "Bench2DriveDatasetConfig"]
