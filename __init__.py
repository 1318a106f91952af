"""stairloc: staircase localization from one RGB-D camera.

Subpackages: ``stairloc.inference`` (numpy + OpenCV + onnxruntime runtime, geometry, pipeline,
CLI), ``stairloc.training`` (torch models), ``stairloc.export`` (ONNX export), ``stairloc.data``
(datasets and synthetic scenes). Only ``inference`` is imported by the CLI at start-up; modules
that need torch import it when called.
"""

__version__ = "0.1.0"
