"""BGR colours of every picture: predicted trajectory #FFB300 (amber), ground truth #39FF14 (green)."""

PRED_BGR = (0, 179, 255)
GT_BGR = (20, 255, 57)
AGENT_BGR = (235, 206, 135)
EGO_BGR = (255, 255, 255)
BACKGROUND_BGR = (24, 24, 24)
