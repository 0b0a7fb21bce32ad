"""Synthetic worlds with known truth, shared by the tests and the benchmarks: one module per world.

``track`` (a rendered row for the tracker), ``yieldmap`` (refine-shaped tables of an orchard),
``triangulate`` (a camera along a row of apples), ``refine`` (fused poses with smooth error),
``association`` (second landmarks and touching neighbours), ``detect`` (canopy frames for the colour
detector), ``onnx`` (a tiny exported YOLO-shaped model) and ``bags`` (small ROS 1 / ROS 2 bags).
Fixtures built on them are in tests/conftest.py.
"""
