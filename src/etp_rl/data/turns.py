"""``turn_class``: the one binning of a relative yaw into the turn words every speaker and annotator uses."""

from __future__ import annotations

import math

__all__ = ["TURN_CLASSES", "turn_class"]

TURN_CLASSES = ("straight", "slight_left", "slight_right", "left", "right", "sharp_left", "sharp_right", "around")


def turn_class(rel_yaw_rad: float, *, around: bool = True) -> str:
    """Bin a relative yaw (radians, + = left, wrapped to (-pi, pi]) into a turn class.

    ``straight`` (< 20 deg), ``slight_left/right`` (< 60), ``left/right`` (< 125), ``sharp_left/right`` (< 160),
    ``around`` (>= 160). ``around=False`` keeps the side above 125 deg too (``sharp_left/right`` up to 180): the
    viewpoint speakers (RxR-like, hallucinating) say which way to turn round ("turn around to your left"), and
    the house world's committed RxR episodes were written with that binning.

    Examples:
        >>> turn_class(math.radians(170)), turn_class(math.radians(170), around=False)
        ('around', 'sharp_left')
        >>> turn_class(math.radians(-90))
        'right'
    """
    d = math.degrees(float(rel_yaw_rad))
    a = abs(d)
    side = "left" if d > 0 else "right"
    if a < 20:
        return "straight"
    if a < 60:
        return f"slight_{side}"
    if a < 125:
        return side
    if a < 160 or not around:
        return f"sharp_{side}"
    return "around"
