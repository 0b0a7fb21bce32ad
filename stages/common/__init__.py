"""Helpers shared by several stages: frames, boxes, matching, MOT I/O, registries, interpolation, images."""
