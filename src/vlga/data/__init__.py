"""Data layer: source adapters (nuScenes-format tables, Bench2Drive), the one sample builder, prepared
storage, the synthetic demo set, loaders."""
