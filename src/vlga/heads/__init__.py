"""Driving read-out heads and their losses (box residual, occupancy, pointmap, Min-SNR flow, UniDriveVLA's
action tokens, waypoint deltas): small modules the experts compose, built on vlga.nn; importing this package
imports none."""
