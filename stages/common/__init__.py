"""Helpers shared by several stages: poses, projection, triangulation, frames, boxes, matching, MOT I/O,
registries, interpolation, segment reductions, image decoding."""
