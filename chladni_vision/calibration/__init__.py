"""Printable targets (ChArUco boards, AprilTag rig frames) and camera calibration.

    >>> from chladni_vision.calibration import calibrate, detect_charuco
    >>> result = calibrate(["v01.jpg", "v02.jpg", ...], "calibration/board.json")
    >>> if result: print(result.camera.K, result.rms_px, result.cv_rms_px)
    ... else: print(result.reason)

Submodules load on first use (OpenCV stays unimported until needed).
"""
from __future__ import annotations

_EXPORTS = {
    "detect_charuco": "detect", "Detection": "detect",
    "calibrate": "camera", "CalibrationResult": "camera", "fit_camera": "camera",
    "cross_validate": "camera", "MODELS": "camera", "ViewReport": "camera",
    "covered_pixels": "quality", "projection_discrepancy_px": "quality", "discrepancy_summary": "quality",
    "default_board": "targets", "board_sheet": "targets", "write_board_sheet": "targets",
    "rig_layout": "targets", "write_rig_sheet": "targets", "SHEETS_MM": "targets",
    "format_report": "report", "write_plots": "report",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name):
    if name in _EXPORTS:
        import importlib

        return getattr(importlib.import_module(f".{_EXPORTS[name]}", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
