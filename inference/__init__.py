"""The robot's runtime: numpy + OpenCV + onnxruntime only.

Model runtimes (``detector``, ``lines/``), the geometry on the aligned depth image
(``geometry/``), the cascade (``pipeline``, ``stream``), bundles, and the common helpers
(``common/``). It imports nothing else of stairloc, so it runs on a base install.
"""
