"""Is the plate held by a clamp ring (or a drum's hoop)? A cue for the boundary condition.

A clamped membrane is tensioned by a ring or hoop that covers its edge, a clamped plate is held
between rings; a simply supported plate rests on a knife edge below it and a free plate on a
bolt: nothing on top. Seen from above a ring is a band just outside the rim that ends at a
second edge concentric with the rim; a plate lying on a table shows the table there, with no
concentric edge (wood grain, clutter and shadows are not concentric or not sustained round
the rim).

``clamp_ring_evidence(grey, rect)`` samples the photo on a polar grid about the plate centre
through the rectification (r = 0.85 .. 1.35 a; lens distortion included), and looks for the
strongest concentric edge beyond the rim's own blur (r >= 1.04 a): its strength is the median
over angles of the radial brightness gradient, compared with the rim's edge and the noise.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

#: Radii sampled (plate radii) and the grid; the ring's outer edge is searched in R_SEARCH.
R_LO, R_HI, N_R, N_THETA = 0.85, 1.35, 101, 360  # n_r = 4 k + 1, n_theta = 4 k
R_SEARCH = (1.04, 1.32)
#: Sharpness of a ring's outer edge (see clamp_ring_evidence).
SHARPNESS = 0.36


@dataclass
class RingEvidence:
    """present: True (a concentric edge outside the rim, sustained round it), False (none),
    None (the annulus is mostly outside the photo); probability: P(ring) from the score;
    score: concentric-edge strength over max(rim edge, noise); outer_over_a: where the edge is."""

    present: bool | None
    probability: float | None = None
    score: float | None = None
    outer_over_a: float | None = None
    details: dict = field(default_factory=dict)


def polar_samples(grey, rect, *, r_lo: float = R_LO, r_hi: float = R_HI, n_r: int = N_R,
                  n_theta: int = N_THETA):
    """(r_over_a (n_r,), values (n_theta, n_r) float32, NaN outside the photo): the photo sampled
    bilinearly on a polar grid of the plate frame (~36 k points: ~2 ms even for 12 MP)."""
    import cv2

    R = float(rect.radius)
    c = np.asarray(rect.center_mm, float)
    r = np.linspace(r_lo, r_hi, n_r)
    t = np.linspace(0.0, 2 * np.pi, n_theta, endpoint=False)
    # The mapping (homography and lens) is smooth: evaluate it exactly on every 4th angle and
    # radius (n_r = 4 k + 1) and interpolate bilinearly between with cv2.remap.
    step = 4
    tc = np.linspace(0.0, 2 * np.pi, n_theta // step + 1)
    rc = r[::step]
    pts = c + R * np.stack([np.cos(tc)[:, None] * rc[None], np.sin(tc)[:, None] * rc[None]], -1).reshape(-1, 2)
    xyc = rect.img_from_plate(pts).reshape(len(tc), len(rc), 2).astype(np.float32)
    jj, ii = np.meshgrid(np.arange(n_r, dtype=np.float32) / step, np.arange(n_theta, dtype=np.float32) / step)
    xy = cv2.remap(xyc, jj, ii, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    g = np.asarray(grey)
    h, w = g.shape[:2]
    inside = (xy[..., 0] >= 0) & (xy[..., 0] <= w - 1) & (xy[..., 1] >= 0) & (xy[..., 1] <= h - 1)
    v = cv2.remap(g, xy[..., 0], xy[..., 1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    v = v.astype(np.float32)
    v[~inside] = np.nan
    return r, v


def clamp_ring_evidence(grey, rect, *, min_valid: float = 0.5) -> RingEvidence:
    """Look for a clamp ring round the plate in a grey photo (see the module docstring).

    grey: the photo (any dtype) in the frame ``rect`` maps; rect: a successful Rectification.
    """
    if not rect or rect.radius is None:
        return RingEvidence(None, details={"reason": "no rectification"})
    r, v = polar_samples(grey, rect)
    ok = np.isfinite(v)
    valid_t = ok.all(axis=1)
    if valid_t.mean() < min_valid:
        return RingEvidence(None, details={"reason": "the annulus round the rim is mostly outside the photo",
                                           "valid_fraction": float(valid_t.mean())})
    v = v[valid_t]
    import cv2

    # Light smoothing along theta (grain, JPEG blocks). A ring's outer edge is a step as sharp
    # as the rim's own edge; a plate's soft shadow on the table is a broad ramp. So compare the
    # brightness change over +-1 sample (0.005 a) with that over +-6 samples, both as medians
    # over the angles (concentric and sustained round the rim).
    v = cv2.GaussianBlur(v, (0, 0), sigmaX=0.7, sigmaY=1.5)
    d1 = np.zeros_like(v)
    d6 = np.zeros_like(v)
    d1[:, 1:-1] = np.abs(v[:, 2:] - v[:, :-2])
    d6[:, 6:-6] = np.abs(v[:, 12:] - v[:, :-12])
    E, B = np.median(d1, axis=0), np.median(d6, axis=0)
    span = (r >= R_SEARCH[0]) & (r <= R_SEARCH[1])
    rim = (r >= 0.96) & (r <= 1.04)
    js = np.nonzero(span)[0]
    sharp = E / np.maximum(B, 1.0)
    j_out = int(js[np.argmax((E * np.minimum(sharp, 1.0))[span])])
    j_rim = int(np.nonzero(rim)[0][np.argmax(E[rim])])
    noise = float(np.percentile(E[span], 25))
    sharp_out, sharp_rim = float(sharp[j_out]), float(sharp[j_rim])
    near = np.abs(r - r[j_out]) <= 0.012
    sustained = float(np.mean(d1[:, near].max(axis=1) > np.maximum(3.0 * np.median(d1[:, span], axis=1), 2.0)))
    contrast = float(E[j_out])
    # A step of >= 6 grey levels (of 255) and over 3x the noise, whose change over +-0.005 a is
    # >= 0.36 of that over +-0.03 a (rings measured 0.36-1.0, plates' shadows 0.2-0.3).
    score = min(contrast / max(6.0, 3.0 * noise), sharp_out / SHARPNESS)
    p = 1.0 / (1.0 + math.exp(-4.0 * (score - 1.0))) if sustained >= 0.5 else min(0.3, 0.6 * sustained)
    present = p >= 0.5
    return RingEvidence(present, probability=float(p), score=float(score), outer_over_a=float(r[j_out]),
                        details={"contrast": contrast, "noise": noise, "sharpness": sharp_out, "rim_sharpness": sharp_rim,
                                 "sustained": sustained})
