"""Textual operator console of the control loop (``groundstation tui``); see ``app.py``."""
