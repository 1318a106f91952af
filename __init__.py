"""stairloc: staircase localization from one RGB-D camera.

Subpackages, in the order a frame's models are made and used: ``stairloc.data`` (datasets,
augmentation, synthetic scenes), ``stairloc.training`` (torch models), ``stairloc.export`` (ONNX
export, bundles), ``stairloc.inference`` (the numpy + OpenCV + onnxruntime runtime the robot
runs), ``stairloc.benchmarks`` and ``stairloc.cli`` (the command line). Modules that need torch
import it when called. This module imports nothing.
"""

__version__ = "0.1.0"
