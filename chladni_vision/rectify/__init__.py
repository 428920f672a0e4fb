"""Rectification of the plate plane: photo -> metric top view (docs/rectification.md).

- ``rectify_markers``: the rig's AprilTag/ArUco tags (or its ChArUco board) -> homography.
- ``rectify_rim``: no markers: the plate rim's ellipse -> circle (with a camera, the plane's
  orientation from the conic).
- ``rectify``: markers when the rig has them, else the rim.
- ``top_view``: warp to a square top view of the plate.
"""
from __future__ import annotations

from ._core import Rectification, as_grey8, distort_px, undistort_px
from .tags import TagDetections, detect_tags, rectify_markers
from .topview import TopView, top_view

__all__ = ["Rectification", "TagDetections", "TopView", "detect_tags", "rectify_markers", "rectify_rim",
           "find_rim", "find_rim_colour", "RimFit", "rectify", "top_view", "undistort_px", "distort_px", "as_grey8",
           "focal_px_from_exif"]


def __getattr__(name):
    if name in ("rectify_rim", "find_rim", "find_rim_colour", "RimFit"):
        from . import rim

        return getattr(rim, name)
    if name == "focal_px_from_exif":
        from .exif import focal_px_from_exif

        return focal_px_from_exif
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def rectify(grey, rig=None, camera=None, *, focal_px: float | None = None, colour=None) -> Rectification:
    """Markers when the rig has them (falling back to the rim when too few are seen), else the rim.

    ``rig`` and ``camera`` may be paths, dicts or loaded objects. ``focal_px``: this photo's
    focal length in px when there is no camera file (e.g. ``focal_px_from_exif(path,
    grey.shape[1::-1])``); used by the rim path only. ``colour``: the photo in BGR or a
    zero-argument callable returning it (or None); the rim path looks at it only when the grey
    rim search fails (a plate as bright as its surroundings), so a loader costs nothing otherwise.
    """
    from ..formats import load_camera, load_rig

    rig = None if rig is None else load_rig(rig)
    camera = None if camera is None else load_camera(camera)
    radius_mm = None
    if rig is not None:
        if rig.plate.shape == "circle":
            radius_mm = rig.plate.radius_mm
        if rig.markers is not None or rig.board is not None:
            rect = rectify_markers(grey, rig, camera)
            if rect:
                return rect
            from .rim import rectify_rim
            fallback = rectify_rim(grey, camera, radius_mm=radius_mm, focal_px=focal_px,
                                   colour=colour) if rig.plate.shape == "circle" else None
            if fallback:
                fallback.details["markers_failed"] = rect.reason
                return fallback
            return rect
        if rig.plate.shape != "circle":
            from ._core import failed

            return failed("rim", f"not circular: the rig's plate is a {rig.plate.shape}; "
                                 "a non-circular plate needs markers")
    from .rim import rectify_rim

    return rectify_rim(grey, camera, radius_mm=radius_mm, focal_px=focal_px, colour=colour)
