# Overlay: train with the past trajectory a closed-loop agent builds from GNSS under the CARLA leaderboard
# (σ 5e-6 deg per latitude / longitude fix, about 0.56 m north-south and 0.41 m east-west; train loader only,
# `vlga.data.past_noise.PastGnssNoise`), into its own run directory.
# Use: vlga fit --config configs/joint_stage.yaml --config configs/gnss_noise.yaml
data:
  past_gnss_noise_deg: 5.0e-6
trainer:
  logger:
    class_path: lightning.pytorch.loggers.CSVLogger
    init_args: {save_dir: runs, name: joint_stage_gnss_noise}
