"""Helpers shared by several stages: frames and WGS84/ENU, boxes, nearest matching, MOT I/O, registries, interpolation, images."""
