"""Figures from runs: summaries of episode pairs, intervals, tables, per-episode facts, goal
checks, calibration and OOD reports, and the monitor replayed offline over logs."""
