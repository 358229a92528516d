"""Bar charts with per-seed dots (`vlga ablate`'s plot): one panel per quantity, side by side, uint8 BGR."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import cv2
import numpy as np

WHITE_BGR = (255, 255, 255)
INK_BGR = (40, 40, 40)
GRID_BGR = (220, 220, 220)
ROW_BGR = ((180, 119, 31), (14, 127, 255), (44, 160, 44), (40, 39, 214), (189, 103, 148))
BASELINE_BGR = (150, 150, 150)
DOT_BGR = (20, 20, 20)
FONT = cv2.FONT_HERSHEY_SIMPLEX


@dataclass(frozen=True)
class Panel:
    """One chart: title, y-axis label, per-bar values (several = seeds: the bar is their mean, each a dot) and
    which bars are reference planners (grey, no dots)."""

    title: str
    y_label: str
    values: Mapping[str, Sequence[float]]
    references: frozenset[str] = frozenset()


def _nice_top(value: float) -> float:
    """Smallest 1/2/5 x 10^k at or above value (the axis top)."""
    if value <= 0:
        return 1.0
    exp = math.floor(math.log10(value))
    for step in (1, 2, 5, 10):
        if step * 10**exp >= value:
            return step * 10**exp
    return 10 ** (exp + 1)


def _text(img: np.ndarray, text: str, org: tuple[int, int], scale: float = 0.45, anchor: str = "left") -> None:
    (w, _), _ = cv2.getTextSize(text, FONT, scale, 1)
    x = org[0] - (w // 2 if anchor == "centre" else w if anchor == "right" else 0)
    cv2.putText(img, text, (x, org[1]), FONT, scale, INK_BGR, 1, cv2.LINE_AA)


def render_panel_bars(panel: Panel, size_hw: tuple[int, int] = (420, 520)) -> np.ndarray:
    """(H, W, 3) uint8 BGR: bars at the mean of each entry's values, its values as dots, a labelled y axis."""
    h, w = size_hw
    img = np.full((h, w, 3), 255, np.uint8)
    left, right, top, bottom = 64, 16, 40, 72
    names = list(panel.values)
    if not names:
        raise ValueError(f"panel {panel.title!r} has no bars")
    flat = [v for vs in panel.values.values() for v in vs]
    if not flat or not all(math.isfinite(v) for v in flat):
        raise ValueError(f"panel {panel.title!r} needs finite values")
    y_top = _nice_top(max(max(flat), 0.0) * 1.05)

    def y_px(v: float) -> int:
        return int(round(h - bottom - (h - bottom - top) * v / y_top))

    _text(img, panel.title, (w // 2, 24), 0.55, "centre")
    for i in range(6):
        v = y_top * i / 5
        cv2.line(img, (left, y_px(v)), (w - right, y_px(v)), GRID_BGR, 1)
        _text(img, f"{v:.3g}", (left - 6, y_px(v) + 4), 0.4, "right")
    cv2.line(img, (left, top), (left, h - bottom), INK_BGR, 1)
    cv2.line(img, (left, h - bottom), (w - right, h - bottom), INK_BGR, 1)
    label = np.full((20, h - top - bottom, 3), 255, np.uint8)
    _text(label, panel.y_label, ((h - top - bottom) // 2, 14), 0.45, "centre")
    img[top:h - bottom, 4:24] = cv2.rotate(label, cv2.ROTATE_90_COUNTERCLOCKWISE)

    slot = (w - left - right) / len(names)
    colour = 0
    for i, name in enumerate(names):
        values = list(panel.values[name])
        mean = float(np.mean(values))
        x0, x1 = int(left + slot * (i + 0.18)), int(left + slot * (i + 0.82))
        reference = name in panel.references
        fill = BASELINE_BGR if reference else ROW_BGR[colour % len(ROW_BGR)]
        colour += 0 if reference else 1
        cv2.rectangle(img, (x0, y_px(mean)), (x1, h - bottom), fill, -1)
        _text(img, f"{mean:.3g}", ((x0 + x1) // 2, y_px(mean) - 6), 0.4, "centre")
        if not reference:
            for j, v in enumerate(values):  # seeds spread across the bar so equal values stay visible
                x = int(x0 + (x1 - x0) * (j + 1) / (len(values) + 1))
                cv2.circle(img, (x, y_px(v)), 4, DOT_BGR, -1, cv2.LINE_AA)
        words = name.replace("_", " ").split()
        for k, line in enumerate([" ".join(words[:2]), " ".join(words[2:])]):
            if line:
                _text(img, line, ((x0 + x1) // 2, h - bottom + 18 + 16 * k), 0.4, "centre")
    return img


def render_bars(panels: Sequence[Panel], caption: str = "") -> np.ndarray:
    """Panels side by side, with an optional caption line underneath: (H, W, 3) uint8 BGR."""
    row = np.concatenate([render_panel_bars(p) for p in panels], axis=1)
    if not caption:
        return row
    strip = np.full((28, row.shape[1], 3), 255, np.uint8)
    _text(strip, caption, (8, 18), 0.42)
    return np.concatenate([row, strip], axis=0)
