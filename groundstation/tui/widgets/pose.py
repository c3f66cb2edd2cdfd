"""The pose panel: the axes under closed-loop control, attitude and heading, position, the pilot's sticks,
and the observer's estimate on every controlled axis besides depth.

Angles are shown in degrees, wrapped to [-180, 180) (the status carries them wrapped);
forces in N, moments in N m.
"""

from __future__ import annotations

import math
from typing import Any

from rich.text import Text

from groundstation.client.status import LoopStatus
from groundstation.tui.widgets.fmt import deg, num
from groundstation.tui.widgets.panels import StatusPanel


class PosePanel(StatusPanel):
    """Axes, attitude, heading (with its reference), x/y when there is a fix, and the pilot."""

    def format(self, status: LoopStatus, width: int) -> Text:
        out = Text(no_wrap=True, overflow="crop")
        axes = status.axes
        out.append("axes ", style="grey62")
        for name in ("x", "y", "z", "roll", "pitch", "yaw"):
            on = name in axes
            out.append(name, style="bold black on deep_sky_blue1" if on else "grey42")
            out.append(" ")
        out.append("\n")
        pose, ref = status.pose, status.ref_pose
        out.append("rll ", style="grey62")
        out.append(deg(pose.get("roll_rad")), style="bold")
        out.append(" ptc ", style="grey62")
        out.append(deg(pose.get("pitch_rad")), style="bold")
        out.append("\nhdg ", style="grey62")
        out.append(deg(pose.get("yaw_rad")), style="bold")
        out.append(" ref ", style="grey62")
        out.append(deg(ref.get("yaw_rad")) if "yaw" in axes else "free", style="gold1")
        out.append("\nx,y ", style="grey62")
        if status.has_position:
            out.append(f"{num(pose.get('x_m'), '+.2f')} {num(pose.get('y_m'), '+.2f')} m", style="bold")
        else:
            out.append("no position fix", style="dim")
        pilot = status.pilot
        out.append("\npilot ", style="grey62")
        if pilot.active:
            out.append(
                f"X {num(pilot.x_n, '+.0f')} Y {num(pilot.y_n, '+.0f')} N N {num(pilot.n_nm, '+.1f')} N·m",
                style="bold green3",
            )
        else:
            out.append("sticks centred", style="dim")
        return out


def unwrap_deg(previous: float, angle_rad: Any) -> float:
    """A heading for a continuous plot: ``angle_rad`` in degrees, the short way from ``previous`` (deg)."""
    if not (isinstance(angle_rad, (int, float)) and math.isfinite(angle_rad)):
        return math.nan
    d = math.degrees(angle_rad)
    if not math.isfinite(previous):
        return d
    return previous + ((d - previous + 180.0) % 360.0 - 180.0)
