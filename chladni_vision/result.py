"""The result of analysing one photo: the JSON object of docs/formats.md as a dataclass."""
from __future__ import annotations

import math
from dataclasses import dataclass, field, fields

# Status words (machine-readable); "ok" is the only success.
STATUS_OK = "ok"
STATUS_NO_PLATE = "no_plate"          # no plate rim and no rig markers found
STATUS_NO_MARKERS = "no_markers"      # a rig was given but too few of its tags were seen
STATUS_NO_PATTERN = "no_pattern"      # plate found, but no sand pattern on it
STATUS_NOT_A_MODE = "not_a_single_mode"  # a pattern, but not one clean circular mode
STATUS_NOT_CIRCULAR = "not_circular"  # the plate is not a circle (e.g. a square plate)
STATUS_UNREADABLE = "unreadable"      # batch rows only: the file could not be read
STATUS_INVALID = "invalid_input"      # batch rows only: a rig/camera file was invalid


@dataclass
class Result:
    """Outcome of ``analyse()``. ``to_dict()`` is the documented JSON object.

    A Result is truthy only when ``status == "ok"``.
    """

    file: str | None = None
    status: str = STATUS_OK
    m: int | None = None
    n: int | None = None
    nodal_diameters: int | None = None
    nodal_circles: int | None = None
    diameter_angles_deg: list[float] = field(default_factory=list)
    circle_radii_over_a: list[float] = field(default_factory=list)
    model: str | None = None
    confidence: float = 0.0
    alternatives: list[dict] = field(default_factory=list)
    plate: dict | None = None
    rectification: dict | None = None
    particles: str | None = None
    error: str | None = None
    # Everything else a person or a benchmark may want (circle fits, residuals,
    # timings); kept out of the top level so the contract stays small.
    details: dict = field(default_factory=dict)

    def __bool__(self) -> bool:
        return self.status == STATUS_OK

    def to_dict(self) -> dict:
        out = {f.name: _jsonable(getattr(self, f.name)) for f in fields(self)}
        if out["error"] is None:
            del out["error"]
        if not out["details"]:
            del out["details"]
        return out

    @classmethod
    def from_dict(cls, d: dict) -> "Result":
        names = {f.name for f in fields(cls)}
        return cls(**{k: v for k, v in d.items() if k in names})

    @classmethod
    def failure(cls, status: str, error: str, file: str | None = None, **kw) -> "Result":
        return cls(file=file, status=status, error=error, **kw)


def _jsonable(v):
    """numpy scalars/arrays -> Python; NaN/inf -> None (JSON has neither)."""
    try:
        import numpy as np
    except ImportError:  # pragma: no cover
        np = None
    if np is not None:
        if isinstance(v, np.ndarray):
            return [_jsonable(x) for x in v.tolist()]
        if isinstance(v, np.generic):
            v = v.item()
    if isinstance(v, float):
        return v if math.isfinite(v) else None
    if isinstance(v, dict):
        return {str(k): _jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    return v
