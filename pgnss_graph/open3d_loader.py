"""Import Open3D on machines without the system libusb.

Open3D's Python module links against ``libusb-1.0.so.0`` at import. Rather than asking users for a
system package (root, distribution-specific), the ``libusb-package`` wheel ships the library and
we load it with ``RTLD_GLOBAL`` before importing Open3D, so the dynamic loader finds it already
resident (the match is by soname). Every module that needs Open3D imports it from here.
"""

from __future__ import annotations

import ctypes
import ctypes.util
from types import ModuleType

_o3d: ModuleType | None = None


def _preload_libusb() -> None:
    if ctypes.util.find_library("usb-1.0"):
        return
    try:
        import libusb_package
    except ImportError:  # pragma: no cover - dependency of the package
        return
    path = libusb_package.get_library_path()
    if path is not None:
        ctypes.CDLL(str(path), mode=ctypes.RTLD_GLOBAL)


def open3d() -> ModuleType:
    """The ``open3d`` module, imported once (with libusb preloaded when needed)."""
    global _o3d
    if _o3d is None:
        _preload_libusb()
        import open3d as o3d

        _o3d = o3d
    return _o3d
