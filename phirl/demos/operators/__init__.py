"""Scripted operators of graded skill, one module per task."""
