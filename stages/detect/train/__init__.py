"""Training the project's own apple detector (``orchard train-detect``): a small anchor-free CenterNet-like
network in plain PyTorch, trained from scratch on the real AppleBBCH81 training split and twin orchards,
exported to ONNX in the YOLOv8 output layout that the ``onnx`` backend decodes.

Modules: :mod:`.model` (the network), :mod:`.data` (training samples, splits, batches), :mod:`.augment`
(scale, crop, flips, colour jitter, blur, mosaic), :mod:`.targets` (heatmap and box targets), :mod:`.loss`,
:mod:`.train` (the loop and validation), :mod:`.export` (ONNX). Only the training command imports torch from
here; the detect stage runs the exported ONNX file.
"""
