"""Closed forms the render tests compare with."""

from __future__ import annotations

import math


def corner_form_factor(a: float, b: float, c: float) -> float:
    """Differential area → parallel rectangle [0, a] × [0, b] at height c, corner above the point."""
    if a == 0 or b == 0:
        return 0.0
    A, B = a / c, b / c
    ra, rb = math.sqrt(1 + A * A), math.sqrt(1 + B * B)
    return (A / ra * math.atan(B / ra) + B / rb * math.atan(A / rb)) / (2 * math.pi)


def rect_form_factor(px: float, py: float, x0: float, x1: float, y0: float, y1: float, h: float) -> float:
    """Up-facing differential area at (px, py, 0) → parallel rectangle [x0,x1]×[y0,y1] at height h.

    Signed sum of four corner rectangles: G(x, y) = sign(x)·sign(y)·F_corner(|x|, |y|) is the
    form factor to [0, x] × [0, y] with orientation, and F = G(x1,y1) − G(x0,y1) − G(x1,y0) + G(x0,y0).
    """
    def g(x: float, y: float) -> float:
        return math.copysign(1, x) * math.copysign(1, y) * corner_form_factor(abs(x), abs(y), h)
    x0, x1, y0, y1 = x0 - px, x1 - px, y0 - py, y1 - py
    return g(x1, y1) - g(x0, y1) - g(x1, y0) + g(x0, y0)
