"""Which LiDAR depths count as ground truth: the paper's valid-pixel set for the pointmap loss (Sec. 3.4)."""

#: Camera-frame depth (z forward, metres) a ground-truth point must have to be written into a pointmap and to
#: count in the pointmap loss: nearer returns are the ego's own body, farther ones are sparse and noisy.
DEPTH_RANGE_M = (0.5, 80.0)
