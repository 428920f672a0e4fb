"""Is the plate held at its centre? A bolt head or hub seen in the top view's grey image.

A centre-held plate (the classic Chladni plate on a driver) shows a bolt head, nut or hub at
its centre: a round disc of its own grey level with a sharp edge. geometry's
``centre_bolt_radius`` finds such a disc in the sand density, so only one whose level lies on
the sand's side of the plate (a bright bolt under white sand's reading). A disc on the other
side (a bright bolt on a plate strewn with dark sand, a dark nut under white sand) reads as bare
plate there, and nothing but a fixture makes it: sand cannot be brighter (darker) than the plate
on the side it does not lie, a bare nodal point is the plate's own level, and glare is smooth.

``centre_disc(top_image, center_px, radius_px, sand_brighter)`` reads the polar warp of the top
view round the centre (0 .. 0.2 a): the angular median of each thin ring (which the m nodal
lines leaving the centre hardly move), the disc's level near the centre and the plate's level
beyond 0.13 a; a disc is where that profile steps from one to the other, sharply (within
SHARP_OVER_A), by CONTRAST_MIN x the profile's own scatter over the plate annulus (turned or
brushed texture, grains), with the disc's side at nearly every angle inside (UNIFORM_IN) and
the plate's at most angles outside (UNIFORM_OUT: the lines cover some).

The pipeline asks for either side (``sand_brighter`` None, session 9): a disc on the sand's
side that geometry's test missed still needs the sharp edge and the uniform inside and outside,
which a heap of sand with lines leaving it does not have (measured in pipeline._read_once).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

#: Radii (over a) of the polar grid, its radial bins and angles.
R_MAX_OVER_A, N_R, N_THETA = 0.2, 120, 360
#: The disc's radius range (over a): a bolt head or hub (the centre-held variants reach 0.1 a).
MIN_OVER_A, MAX_OVER_A = 0.025, 0.12
#: The plate's level: the annulus beyond the largest disc.
PLATE_ANNULUS_OVER_A = (0.13, 0.2)
#: The step from 25 % to 75 % of the disc's contrast within this radial distance (over a).
SHARP_OVER_A = 0.02
#: Contrast over the plate annulus's scatter (robust SD of its ring medians and of its angles'
#: medians: turned or brushed texture), and at least this share of the plate level. Measured on
#: seven benchmark sets (1296 single modes) with the other tests as here: 46 centre-held plates
#: and 1 other (contrast 0.7, 4.8 % of the level) pass them; these thresholds keep 37 and none.
CONTRAST_MIN, CONTRAST_MIN_REL = 1.0, 0.06
#: Angles on the disc's side of the half-way level inside (0.3 .. 0.8 of the radius), on the
#: plate's side just outside.
UNIFORM_IN, UNIFORM_OUT = 0.85, 0.7


@dataclass
class CentreDisc:
    """radius_over_a: the disc's radius (None: no disc); contrast: its step over the plate's
    scatter; details: the levels and uniformities read."""

    radius_over_a: float | None
    contrast: float | None = None
    details: dict = field(default_factory=dict)

    def __bool__(self) -> bool:
        return self.radius_over_a is not None


def centre_disc(top_image, center_px, radius_px, sand_brighter: bool | None) -> CentreDisc:
    """A round disc at the centre on the side of the plate's level that sand cannot reach.

    top_image: grey (H, W) or BGR (H, W, 3) top view; center_px: (x, y); radius_px: rim radius
    in top-view px; sand_brighter: segmentation's sand brightness (None: either side counts).
    """
    import cv2

    img = np.asarray(top_image)
    if img.ndim == 3:
        img = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
    if img.ndim != 2 or img.size == 0:
        raise ValueError(f"top_image: expected a grey or BGR image, got shape {img.shape}")
    R = float(radius_px)
    if not (np.isfinite(R) and R > 0):
        raise ValueError(f"radius_px: must be a positive number, got {radius_px!r}")
    c = (float(center_px[0]), float(center_px[1]))
    flags = cv2.WARP_POLAR_LINEAR | cv2.INTER_LINEAR | cv2.WARP_FILL_OUTLIERS
    rr = R_MAX_OVER_A * R
    H, W = img.shape
    if c[0] - rr < 0 or c[1] - rr < 0 or c[0] + rr > W - 1 or c[1] + rr > H - 1:
        return CentreDisc(None, details={"reason": "centre region not fully in view"})
    P = cv2.warpPolar(np.ascontiguousarray(img, np.float32), (N_R, N_THETA), c, rr, flags)
    r = (np.arange(N_R) + 0.5) * (R_MAX_OVER_A / N_R)
    prof = np.median(P, axis=0)                             # angular median per ring
    pl = (r >= PLATE_ANNULUS_OVER_A[0]) & (r < PLATE_ANNULUS_OVER_A[1])
    plate = float(np.median(prof[pl]))
    ang = np.median(P[:, pl], axis=1)                       # per-angle median over the annulus
    mad = lambda v: 1.4826 * float(np.median(np.abs(v - np.median(v))))  # noqa: E731
    scatter = max(mad(prof[pl]), mad(ang), 1e-6)
    disc = float(np.median(prof[r < 0.6 * MIN_OVER_A]))
    step = disc - plate
    out = {"plate_level": plate, "disc_level": disc, "scatter": scatter}
    side = 1.0 if step > 0 else -1.0
    contrast = abs(step) / scatter
    out["contrast"] = contrast
    if contrast < CONTRAST_MIN or abs(step) < CONTRAST_MIN_REL * max(abs(plate), 1e-6):
        return CentreDisc(None, contrast, {**out, "reason": "no contrast"})
    if sand_brighter is not None and (side > 0) == bool(sand_brighter):
        return CentreDisc(None, contrast, {**out, "reason": "on the sand's side"})
    # the edge: where the ring medians cross half-way, first from the centre
    u = side * (prof - plate) / abs(step)                   # 1 on the disc, 0 on the plate
    below = np.flatnonzero(u < 0.5)
    if not len(below):
        return CentreDisc(None, contrast, {**out, "reason": "no edge"})
    j = int(below[0])
    b = float(r[j])
    out["edge_over_a"] = b
    if not (MIN_OVER_A <= b <= MAX_OVER_A):
        return CentreDisc(None, contrast, {**out, "reason": "edge outside the bolt range"})
    hi = np.flatnonzero(u[:j + 1] >= 0.75)
    lo = np.flatnonzero(u[j:] <= 0.25)
    width = (r[j + lo[0]] if len(lo) else np.inf) - (r[hi[-1]] if len(hi) else 0.0)
    out["edge_width_over_a"] = float(width)
    if width > SHARP_OVER_A:
        return CentreDisc(None, contrast, {**out, "reason": "soft edge"})
    mid = 0.5 * (disc + plate)
    inner = (r >= 0.3 * b) & (r <= 0.8 * b)
    outer = (r >= b + 0.01) & (r <= b + 0.04)
    f_in = float(np.mean(side * (np.median(P[:, inner], axis=1) - mid) > 0)) if inner.any() else 0.0
    f_out = float(np.mean(side * (np.median(P[:, outer], axis=1) - mid) < 0)) if outer.any() else 0.0
    out.update(uniform_in=f_in, uniform_out=f_out)
    if f_in < UNIFORM_IN or f_out < UNIFORM_OUT:
        return CentreDisc(None, contrast, {**out, "reason": "not round"})
    return CentreDisc(b, contrast, out)
