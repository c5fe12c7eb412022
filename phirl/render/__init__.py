"""Rendering demos to clips and posters for the annotation app."""
