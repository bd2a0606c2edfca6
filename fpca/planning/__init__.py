"""Trajectory generation: planner, baselines, metrics."""
