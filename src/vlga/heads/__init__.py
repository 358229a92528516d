"""Driving read-out heads and their losses (detection, map, occupancy, ego status, pointmap, action
conditioning): small modules the experts compose, built on vlga.nn; importing this package imports none."""
