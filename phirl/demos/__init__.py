"""Demonstrations: robomimic HDF5 io, scripted operators, generation."""
