"""Helpers shared by several stages (pose interpolation, projection)."""
