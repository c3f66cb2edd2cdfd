"""Offline tools over the loop and the simulator: the experiment, reports, metrics, figures, benchmarks."""
