"""The TUI's port to the control loop: ``groundstation.client.LoopClient`` (one client for the TUI,
scripts and tools; this module keeps the TUI's import path)."""

from groundstation.client.loop import LoopClient, PresenceCallback, Status, StatusCallback

__all__ = ["LoopClient", "PresenceCallback", "Status", "StatusCallback"]
