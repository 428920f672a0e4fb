"""Synthetic photos of sand on vibrating plates and membranes, with full ground truth.

The test bed of the analysis: it uses only chladni_vision.physics and chladni_vision.formats,
never the analysis stages. See docs/synthetic.md.

    >>> from chladni_vision.synthetic import Scene, render, write
    >>> r = render(Scene(model="clamped-membrane", m=2, n=3), seed=1)
    >>> write(r, "out", "case000")          # out/case000.jpg, .rig.json, .camera.json, .truth.json
"""
from __future__ import annotations

from .scene import (DARK_SANDS, DEFAULT_RANGES, LIGHT_PLATES, PLATE_LOOKS, SAND_COLOURS, TABLES,
                    Degradations, Look, Pose, Sand, Scene, Superposition, default_camera, default_rig,
                    random_scene, scene_from_dict)

__all__ = ["Scene", "Pose", "Sand", "Superposition", "Look", "Degradations", "default_camera",
           "default_rig", "random_scene", "scene_from_dict", "render", "write", "Rendered",
           "DEFAULT_RANGES", "PLATE_LOOKS", "LIGHT_PLATES", "SAND_COLOURS", "DARK_SANDS", "TABLES",
           "render_dataset", "load_recipe"]


def __getattr__(name):
    if name in ("render", "write", "Rendered"):
        from . import renderer as _r

        return getattr(_r, name)
    if name in ("render_dataset", "load_recipe"):
        from . import dataset as _d

        return getattr(_d, name)
    raise AttributeError(f"module 'chladni_vision.synthetic' has no attribute {name!r}")
