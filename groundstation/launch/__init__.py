"""Starting processes: the embedded default (simulator + loop + TUI) and a ``sim-vehicle`` child."""
