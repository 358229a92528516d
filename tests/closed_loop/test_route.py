"""Route following: targets advance as route points are reached, and the last point stays the target."""

import numpy as np

from vlga.closed_loop.route import RouteFollower

POINTS = np.array([[0.0, 0.0], [10.0, 0.0], [20.0, 0.0], [30.0, 0.0]])


def test_target_advances_when_points_are_reached():
    route = RouteFollower(POINTS, [4, 4, 1, 4], min_distance_m=4.0)
    target, option = route.step(np.array([0.0, 0.0]))
    assert target.tolist() == [10.0, 0.0] and option == 4
    target, _ = route.step(np.array([5.0, 0.0]))  # 5 m from point 1: not reached yet
    assert target.tolist() == [10.0, 0.0]
    target, option = route.step(np.array([7.0, 0.5]))  # within 4 m of point 1
    assert target.tolist() == [20.0, 0.0] and option == 1
    for x in (18.0, 28.0, 31.0):
        target, _ = route.step(np.array([x, 0.0]))
    assert target.tolist() == [30.0, 0.0]


def test_points_beyond_the_lookahead_are_not_skipped_to():
    # An ego that comes within 4 m of a point more than 50 m of route ahead does not jump to it.
    loop = np.array([[0.0, 0.0], [30.0, 0.0], [60.0, 0.0], [60.0, 30.0], [1.0, 2.0], [0.0, 30.0]])
    route = RouteFollower(loop, [4] * 6, min_distance_m=4.0, max_distance_m=50.0)
    target, _ = route.step(np.array([0.0, 0.0]))
    assert target.tolist() == [30.0, 0.0]
