"""Reward shaping from subgoals: potentials, subgoals, DTA and NRS (arrives with its issue)."""
