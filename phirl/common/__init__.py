"""Pieces shared by the algorithms and the training loop."""
