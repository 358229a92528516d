"""Model code VLGA inherits and its experts wrap, implemented natively in plain PyTorch and read from the source
projects' published checkpoints: Qwen3-VL's vision tower (``qwen3_vl``, inside the understanding expert) and
UniDriveVLA's sparse perception front end (``unidrivevla``, inside the perception expert).

Nothing here is a plug-in kind: third parties extend vlga through ``vlga.experts`` and ``vlga.backbones``.
Importing this package imports no implementation.
"""
