"""Let PyPI's torchvision import on the CPU build of torch (the peers venv's), before LeRobot imports it.

torchvision's wheels on PyPI link its C++ ops against CUDA torch; with CPU torch they do not load, and
torchvision 0.28 then fails at import, registering fake kernels for ``nms`` / ``qnms`` that no library
defined. Defining those two schemas first lets it import; LeRobot uses only its pure-Python transforms.
"""

from __future__ import annotations

import torch


def install() -> None:
    try:
        import torchvision  # noqa: F401

        return
    except RuntimeError:
        pass
    lib = torch.library.Library("torchvision", "DEF")
    for op in ("nms", "qnms"):
        lib.define(f"{op}(Tensor dets, Tensor scores, float iou_threshold) -> Tensor")
    _KEEP.append(lib)


_KEEP: list[torch.library.Library] = []
