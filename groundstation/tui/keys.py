"""Key bindings and command-palette entries of the ground-station TUI (one table)."""

from __future__ import annotations

from dataclasses import dataclass

from textual.binding import Binding

ESTOP_KEY = "x"
ARM_KEY = "a"
ACK_KEY = "k"
NUDGE = Binding.Group("Nudge", compact=True)

BINDINGS = [
    Binding(ESTOP_KEY, "estop", "E-STOP", priority=True, tooltip="Zero thrust and disarm, now"),
    Binding("ctrl+x", "estop", "E-STOP", show=False, priority=True),  # also while typing
    Binding(ARM_KEY, "arm", "Arm", tooltip="Arm the vehicle (asks for confirmation)"),
    Binding("d", "disarm", "Disarm"),
    Binding("c", "cycle_controller", "PD/RPD", tooltip="Switch controller (bumpless)"),
    Binding("t", "toggle_trajectory", "Traj", tooltip="Start / stop the paper trajectory"),
    Binding("h", "hold", "Hold", tooltip="Hold the current depth"),
    Binding("up", "nudge_up", "Nudge", key_display="↑", group=NUDGE, tooltip="Set-point shallower"),
    Binding("down", "nudge_down", "Nudge", key_display="↓", group=NUDGE, tooltip="Set-point deeper"),
    Binding("g", "edit_gains", "Gains"),
    Binding(ACK_KEY, "ack_alarm", "Ack"),
    Binding("q", "quit", "Quit", tooltip="Quit the TUI; the control loop keeps running"),
    Binding("Q", "quit_and_stop", "Quit+stop", show=False, tooltip="Stop the control loop, then quit"),
]


@dataclass(frozen=True, slots=True)
class PaletteEntry:
    """One command-palette entry: title, help text and the action it runs."""

    title: str
    help: str
    action: str


PALETTE = (
    PaletteEntry("E-STOP", f"[{ESTOP_KEY}] zero thrust and disarm immediately", "estop"),
    PaletteEntry("Arm", f"[{ARM_KEY}] arm the vehicle (asks for confirmation)", "arm"),
    PaletteEntry("Disarm", "[d] zero thrust, disarmed", "disarm"),
    PaletteEntry("Cycle controller", "[c] PD -> RPD -> ... (bumpless switch)", "cycle_controller"),
    PaletteEntry("Start / stop trajectory", "[t] the paper's depth trajectory", "toggle_trajectory"),
    PaletteEntry("Hold depth", "[h] hold the current measured depth", "hold"),
    PaletteEntry("Nudge set-point up", "[↑] hold set-point shallower", "nudge_up"),
    PaletteEntry("Nudge set-point down", "[↓] hold set-point deeper", "nudge_down"),
    PaletteEntry("Edit gains", "[g] the active controller's gains", "edit_gains"),
    PaletteEntry("Acknowledge alarm", f"[{ACK_KEY}] clear the alarm banner", "ack_alarm"),
    PaletteEntry("Quit (loop keeps running)", "[q] close the TUI only", "quit"),
    PaletteEntry("Quit and stop the loop", "[Q] shut the control loop down, then quit", "quit_and_stop"),
)
