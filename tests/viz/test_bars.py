"""Bar charts: bar heights proportional to the mean of each entry's values, one dot per seed, bad input refused."""

import cv2
import numpy as np
import pytest

from vlga.viz.bars import BASELINE_BGR, DOT_BGR, ROW_BGR, Panel, render_bars, render_panel_bars


def _bar_top(img, colour):
    """First and last row, and the column span, of the filled bar of ``colour`` (rows with >= 20 such pixels,
    so anti-aliased text of a similar grey does not count)."""
    hits = (img == np.array(colour, np.uint8)).all(axis=-1)
    rows = np.nonzero(hits.sum(axis=1) >= 20)[0]
    cols = np.nonzero(hits[rows].any(axis=0))[0]
    return rows.min(), rows.max(), cols.min(), cols.max()


def test_bar_heights_follow_the_means_and_seeds_are_dots():
    panel = Panel("L2", "m", {"a": [2.0], "b": [4.0, 6.0], "cv": [3.0]}, frozenset({"cv"}))
    img = render_panel_bars(panel, (420, 520))
    top_a, base_a, *_ = _bar_top(img, ROW_BGR[0])
    top_b, base_b, c0, c1 = _bar_top(img, ROW_BGR[1])
    top_cv, base_cv, *_ = _bar_top(img, BASELINE_BGR)
    assert base_a == base_b == base_cv  # one axis
    heights = np.array([base_a - top_a, base_b - top_b, base_cv - top_cv], float)
    # the axis runs to 10 (the first 1/2/5 step above 1.05 x the largest value, 6) over the 420 - 40 - 72 px
    # plot height; b's bar stands at its mean, 5
    np.testing.assert_allclose(heights, np.array([2.0, 5.0, 3.0]) * (420 - 40 - 72) / 10, atol=1.5)
    # two seed dots inside b's bar, none on the reference bar
    dots = (img == np.array(DOT_BGR, np.uint8)).all(axis=-1).astype(np.uint8)
    count, _, stats, centres = cv2.connectedComponentsWithStats(dots)
    xs = sorted(c[0] for c in centres[1:])
    assert count - 1 == 3  # a's one seed and b's two; the reference bar has none
    assert sum(c0 <= x <= c1 for x in xs) == 2


def test_panels_side_by_side_and_bad_input():
    panels = [Panel("L2", "m", {"a": [1.0]}), Panel("Col", "%", {"a": [0.0]})]
    img = render_bars(panels, "caption")
    assert img.dtype == np.uint8 and img.shape == (420 + 28, 2 * 520, 3)
    with pytest.raises(ValueError, match="no bars"):
        render_panel_bars(Panel("x", "y", {}))
    with pytest.raises(ValueError, match="finite"):
        render_panel_bars(Panel("x", "y", {"a": [float("nan")]}))
