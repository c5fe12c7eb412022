"""Reward networks (g, h) shared by every method."""
