"""Torch models to single self-contained ONNX files (checked against torch), their int8 / fp16
versions, and the verified bundle folder the robot loads. Needs the [train] extra."""
