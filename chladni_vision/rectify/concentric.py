"""The plate centre from nodal circles concentric with the rim: a rim-only view without a camera.

Without a camera file the rim's pose needs a focal length, and an assumed one biases the plate
centre (0.4 / 0.9 / 1.3 mm at 10 / 20 / 30 deg, docs/rectification.md). The nodal circles of a
mode are concentric with the rim, and two concentric circles fix the plane's vanishing line
with no camera at all (``conic.vanishing_line_from_concentric``): the centre's image is its
pole, and the line with the rim's conic gives a rectification up to a similarity
(``conic.rectify_from_line``). The pipeline samples the circles' ridges in its first top view
(:func:`nodal_circle_points`), maps them back to the photo, and :func:`rectify_concentric`
re-rectifies when the two centres agree. With a camera file the focal length is known and each
circle's own pose gives the centre, free of the rim's edge errors (a clamped rim's heap of sand).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from ._core import Rectification, apply_h, distort_px, finish, undistort_px
from .conic import (centre_from_line, circle_poses, conic_from_ellipse, ellipse_distance, ellipse_from_conic,
                    fit_conic, focal_from_line, rectify_from_line, vanishing_line_from_concentric)

#: Circles used: inside 0.2-0.85 of the rim (a circle near the rim says little about the line:
#: beta = 1 - rho^2 -> 0; a small one is a few px), with sand on >= this share of the angles.
RHO_RANGE = (0.2, 0.85)
MIN_COVERAGE = 0.6
#: Ridge scatter (over the band's half width) beyond which a circle's points are noise: a
#: ridge read in a band of noise spreads over it (0.5-0.7 for noise, 0.05-0.32 for sand lines).
MAX_SCATTER = 0.35
#: Nodal circles of real plates are not exactly concentric (mode splitting, an uneven plate or
#: clamp): an offset of this much of the radius in the plate itself, taken as a systematic term
#: of the centre's uncertainty (amplified as 1 / (1 - rho^2), like the fit's own offsets).
PHYSICAL_OFFSET_OVER_A = 0.002
#: With a camera: a circle is used when its own plane normal's jackknife spread is below this (deg).
MAX_NORMAL_SD_DEG = 1.0


@dataclass
class CirclePoints:
    """Ridge points of one nodal circle in the photo (px, input frame), from a top view."""

    radius_over_a: float
    points_px: np.ndarray
    coverage: float          # share of the sampled angles with a ridge point
    scatter_over_band: float = 0.0   # robust spread of the ridge about a smooth curve / band half width
    angles_rad: np.ndarray | None = None   # the top view's angle of each point (for the sectors)


def nodal_circle_points(evidence, top, circles, *, diameters_deg=(), width_over_a: float = 0.03,
                        n_angles: int = 360) -> list[CirclePoints]:
    """Per nodal circle (geometry's NodalCircle: radius_over_a, center_offset_over_a), the
    sand ridge's centre along 360 radial lines of the top view (weighted mean radius of the
    highest peak's lobe above half its height in a band of +-max(1.5 line widths, 0.03 a)), where the ridge is
    clear of the band's ends and of the nodal diameters, mapped to photo px."""
    import cv2

    ev = np.asarray(evidence, np.float32)
    R = float(top.radius_px)
    cx, cy = map(float, top.center_px)
    half = max(1.5 * float(width_over_a), 0.03) * R
    th = np.linspace(0.0, 2 * np.pi, n_angles, endpoint=False)
    keep_th = np.ones(n_angles, bool)
    out = []
    for c in circles:
        rho = float(c.radius_over_a)
        if not RHO_RANGE[0] <= rho <= RHO_RANGE[1]:
            continue
        off = getattr(c, "center_offset_over_a", (0.0, 0.0)) or (0.0, 0.0)
        ox, oy = cx + float(off[0]) * R, cy + float(off[1]) * R
        r0 = rho * R
        rr = np.arange(r0 - half, r0 + half + 0.25, 0.5)
        keep_th[:] = True
        for d in diameters_deg:
            # Where a diameter crosses the circle its sand fills the band: no ridge to read.
            dd = np.abs((np.degrees(th) - float(d) + 90.0) % 180.0 - 90.0)
            keep_th &= dd > np.degrees(1.5 * half / r0)
        mx = (ox + np.cos(th)[:, None] * rr[None, :]).astype(np.float32)
        my = (oy + np.sin(th)[:, None] * rr[None, :]).astype(np.float32)
        prof = cv2.remap(ev, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
        base = prof - prof.min(axis=1, keepdims=True)
        peak = base.max(axis=1)
        i_pk = np.argmax(base, axis=1)
        # The centroid of the highest peak's own lobe above half its height: a pedestal over
        # the whole band, or many noise peaks, would pull it toward the band's middle, i.e.
        # toward the first pass's centre (noise must scatter, to be told from a line).
        idx = np.arange(len(rr))
        above = base > 0.5 * peak[:, None]
        left = np.maximum.accumulate(np.where(above, -1, idx[None, :]), axis=1)
        right = np.minimum.accumulate(np.where(above, len(rr), idx[None, :])[:, ::-1], axis=1)[:, ::-1]
        rows = np.arange(len(th))
        lobe = (idx[None, :] > left[rows, i_pk][:, None]) & (idx[None, :] < right[rows, i_pk][:, None])
        w = np.where(lobe, base - 0.5 * peak[:, None], 0.0)
        r_c = (w * rr[None, :]).sum(axis=1) / np.maximum(w.sum(axis=1), 1e-12)
        inner = (i_pk > 1) & (i_pk < len(rr) - 2)
        strong = peak > 0.3 * np.percentile(peak[keep_th], 90) if keep_th.any() else peak > 0
        ok = keep_th & inner & strong & (peak > 0)
        if ok.sum() < 12:
            continue
        # Scatter of the ridge about a smooth curve (harmonics 0-2: a shifted, oval circle): a
        # sand line gives a small fraction of the band; noise read as a ridge fills the band
        # (uniform: 0.58 of its half width).
        tk = th[ok]
        B = np.column_stack([np.ones_like(tk), np.cos(tk), np.sin(tk), np.cos(2 * tk), np.sin(2 * tk)])
        dev = r_c[ok] - B @ np.linalg.lstsq(B, r_c[ok], rcond=None)[0]
        scatter = 1.4826 * float(np.median(np.abs(dev - np.median(dev)))) / half
        pts_top = np.c_[ox + np.cos(tk) * r_c[ok], oy + np.sin(tk) * r_c[ok]]
        out.append(CirclePoints(rho, top.img_from_top(pts_top), float(ok.sum()) / max(int(keep_th.sum()), 1),
                                scatter, tk))
    return out


@dataclass
class ConcentricFit:
    """The outcome of :func:`rectify_concentric`: ``rect`` the new rectification (None when not
    used), ``reason`` why not, ``details`` what was measured (always)."""

    rect: Rectification | None
    reason: str | None = None
    details: dict = field(default_factory=dict)

    def __bool__(self) -> bool:
        return self.rect is not None


def _aligned_frame(rect, C_rim, line):
    """rect's plate frame units from the rim's conic and a vanishing line (both in undistorted
    px), rotated to match the old frame over the rim (least squares), or None."""
    Hc = rectify_from_line(C_rim, line)
    if Hc is None:
        return None
    R = float(rect.radius)
    t = np.linspace(0, 2 * np.pi, 90, endpoint=False)
    c0 = np.asarray(rect.center_mm, float)
    rim_u = apply_h(np.linalg.inv(rect.H_plate_from_img), R * np.c_[np.cos(t), np.sin(t)] + c0)
    q_old = R * np.c_[np.cos(t), np.sin(t)]
    q_new = R * apply_h(Hc, rim_u)
    ang = math.atan2(float(np.sum(q_new[:, 0] * q_old[:, 1] - q_new[:, 1] * q_old[:, 0])),
                     float(np.sum(q_new[:, 0] * q_old[:, 0] + q_new[:, 1] * q_old[:, 1])))
    ca, sa = math.cos(ang), math.sin(ang)
    H = np.array([[R * ca, -R * sa, c0[0]], [R * sa, R * ca, c0[1]], [0, 0, 1.0]]) @ Hc
    return H / H[2, 2]


def _rim_conic_u(rect) -> np.ndarray:
    """The rim's conic in undistorted px, exactly as the rectification has it (its circle of
    radius R about the centre, mapped by H): the distorted photo's ellipse is not a conic of the
    undistorted frame."""
    R = float(rect.radius)
    cx, cy = map(float, rect.center_mm)
    Cp = np.array([[1.0, 0, -cx], [0, 1.0, -cy], [-cx, -cy, cx * cx + cy * cy - R * R]])
    H = rect.H_plate_from_img
    C = H.T @ Cp @ H
    return C / np.linalg.norm(C)


def _other_pose_centre(rect, C_rim, image_size):
    """The plate centre (px) of the rim conic's other pose solution under the rim path's
    pinhole (its focal length, principal point at the image centre), or None."""
    f = rect.details.get("focal_px")
    if image_size is None or not f or rect.details.get("frontal"):
        return None
    w, h = image_size
    K = np.array([[f, 0, (w - 1) / 2.0], [0, f, (h - 1) / 2.0], [0, 0, 1.0]])
    sols = circle_poses(C_rim, K)
    if len(sols) < 2:
        return None
    cs = [apply_h(np.linalg.inv(s_["H_circle_from_img"]), [[0.0, 0.0]])[0] for s_ in sols]
    cur = np.asarray(rect.plate_center_px, float)
    return max(cs, key=lambda c: float(np.hypot(*(c - cur))))


def _angles(c: CirclePoints) -> np.ndarray:
    if c.angles_rad is not None:
        return np.asarray(c.angles_rad)
    # Points without their top-view angles: the angle about their own mean.
    d = np.asarray(c.points_px) - np.mean(c.points_px, axis=0)
    return np.arctan2(d[:, 1], d[:, 0]) % (2 * np.pi)


def _centre_mm(H, C_rim, line):
    c = centre_from_line(C_rim, line)
    return None if c is None else apply_h(H, [c])[0]


def rectify_concentric(rect: Rectification, circles: list[CirclePoints], *,
                       image_size=None) -> ConcentricFit:
    """Re-rectify a rim-only view from the rim's conic and the nodal circles concentric with it
    (points in photo px, :func:`nodal_circle_points`). With a camera file: each circle's own
    pose (:func:`_concentric_with_camera`). Without one, as follows.

    Used when: the rectification is a rim one, >= 1 circle is seen on >=
    MIN_COVERAGE of its angles with a ridge scatter <= MAX_SCATTER, the vanishing line misses
    the rim, and the circles' centre is within 2 sigma of the rim's own (their uncertainties in
    quadrature) or, failing that, of the rim conic's other pose solution under the rim path's
    pinhole (needs ``image_size`` (w, h), which also reports the focal length the line
    implies). The centre taken is the inverse-variance mean of the two (the rim's uncertainty
    covers its assumed focal length), its polar the vanishing line; the new frame keeps the old
    one's rotation (least squares over the rim). ``details["centre_uncertainty_mm"]`` is the
    combined uncertainty; the circles' own, ``details["concentric"]["centre_uncertainty"]``,
    adds in quadrature: the rim ellipse's centre error (0.3 px + its residual over
    sqrt(points)), the line's fit (a delete-a-sector jackknife over 8 sectors: the ridge's
    errors are correlated along it), the rim's low-harmonic edge errors (the centre's shift
    per px of rim-ellipse error x the rim residual over its traced share) and
    PHYSICAL_OFFSET_OVER_A / (1 - rho^2) (real nodal circles are not exactly concentric).
    """
    d: dict = {}
    if not rect or rect.method != "rim" or rect.rim_ellipse_px is None:
        return ConcentricFit(None, "not a rim-only rectification", d)
    use = [c for c in circles if c.coverage >= MIN_COVERAGE and len(c.points_px) >= 12
           and c.scatter_over_band <= MAX_SCATTER]
    d["circles_seen"] = len(circles)
    d["circles_used"] = len(use)
    if not use:
        return ConcentricFit(None, f"no clean nodal circle in {RHO_RANGE} a seen on >= {MIN_COVERAGE:.0%} of it", d)
    if rect.camera is not None:
        return _concentric_with_camera(rect, use, d)
    C_rim = conic_from_ellipse(rect.rim_ellipse_px)
    fit = vanishing_line_from_concentric(C_rim, [c.points_px for c in use])
    if fit is None:
        return ConcentricFit(None, "the circles give no vanishing line", d)
    d.update(rms_px=round(fit["rms_px"], 3), n_points=fit["n_points"],
             beta=[round(b, 4) for b in fit["beta"]],
             radii_over_a=[round(c.radius_over_a, 4) for c in use])
    H = _aligned_frame(rect, C_rim, fit["line"])
    if H is None:
        return ConcentricFit(None, "the vanishing line meets the rim", d)
    H_old = rect.H_plate_from_img
    R = float(rect.radius)
    c_px = centre_from_line(C_rim, fit["line"])
    old_c = apply_h(H_old, [c_px])[0] - np.asarray(rect.center_mm)   # the new centre in the old frame
    shift = float(np.hypot(*old_c))
    # The fit's part: a delete-a-sector jackknife over 8 sectors of the top view's angle (the
    # ridge points' errors are correlated along the line, so their residual understates it).
    c0 = np.array(rect.center_mm, float)
    reps = []
    for k in range(8):
        sub = [c.points_px[(np.floor(_angles(c) / (np.pi / 4)) % 8) != k] for c in use]
        fk = vanishing_line_from_concentric(C_rim, sub)
        ck = None if fk is None else _centre_mm(H, C_rim, fk["line"])
        if ck is not None:
            reps.append(ck)
    if len(reps) < 6:
        return ConcentricFit(None, "the circles' sectors give no stable centre", d)
    reps = np.asarray(reps)
    line_term = math.sqrt((len(reps) - 1) / len(reps) * float(np.sum((reps - reps.mean(axis=0)) ** 2)))
    # The rim's part: its ellipse centre as the rim path has it, and its shape errors over whole
    # arcs (each ellipse parameter moved by 1 px, the whole estimate redone).
    per_px = R / float(rect.plate_radius_px)
    resid = float(rect.details.get("rim_residual_px") or 0.0)
    n_rim = 720 * float(rect.details.get("rim_coverage") or 1.0)
    fit_term = (0.3 + resid / math.sqrt(max(n_rim, 1.0))) * per_px
    e = np.array(rect.rim_ellipse_px, float)
    sens2 = 0.0
    for k in range(4):
        e2 = e.copy()
        e2[k] += 1.0
        C2 = conic_from_ellipse(e2)
        f2 = vanishing_line_from_concentric(C2, [c.points_px for c in use])
        c2 = None if f2 is None else centre_from_line(C2, f2["line"])
        if c2 is not None:
            sens2 += float(np.sum((apply_h(H, [c2])[0] - c0) ** 2))
    cover = float(rect.details.get("rim_coverage") or 1.0)
    arc_term = math.sqrt(sens2) * resid / max(cover, 0.25)
    rho_eff = max(c.radius_over_a for c in use)
    phys_term = PHYSICAL_OFFSET_OVER_A * R / (1.0 - min(rho_eff, 0.9) ** 2)
    unc = math.sqrt(fit_term ** 2 + line_term ** 2 + arc_term ** 2 + phys_term ** 2)
    old_unc = float(rect.details.get("centre_uncertainty_mm") or 0.0)
    if image_size is not None:
        # The focal length this line implies (principal point at the image centre): a check,
        # not an input (0.8-1.2 x the long side for real phones; undetermined near frontal).
        wi, hi = image_size
        f_px, f_bad = focal_from_line(C_rim, fit["line"], ((wi - 1) / 2.0, (hi - 1) / 2.0))
        d["focal_px_implied"] = None if f_px is None else round(f_px, 1)
        d["focal_inconsistency"] = None if f_bad is None else round(f_bad, 4)
    d.update(shift=round(shift, 4), centre_uncertainty=round(unc, 4),
             centre_uncertainty_parts={"rim": round(fit_term, 4), "line": round(line_term, 4),
                                       "arcs": round(arc_term, 4), "physical": round(phys_term, 4)},
             rim_centre_uncertainty=round(old_unc, 4), centre_px=[round(float(c_px[0]), 2), round(float(c_px[1]), 2)],
             rim_centre_px=[round(float(v), 2) for v in rect.plate_center_px])
    rim_c = np.asarray(rect.plate_center_px, float)
    if shift > 2.0 * math.hypot(unc, old_unc):
        # The rim's conic has two pose solutions; the rim path chose one by the pattern's
        # symmetry or the aim. The circles decide between them (as a clamp ring's edge does).
        alt = _other_pose_centre(rect, C_rim, image_size)
        alt_shift = None if alt is None else float(np.hypot(*(apply_h(H_old, [c_px])[0] - apply_h(H_old, [alt])[0])))
        if alt_shift is None or alt_shift > 2.0 * math.hypot(unc, old_unc):
            return ConcentricFit(None, f"the circles' centre is {shift:.3g} from the rim's "
                                       f"(> 2 x {math.hypot(unc, old_unc):.3g})", d)
        rim_c = alt
        d.update(rim_pose="the other solution", alt_shift=round(alt_shift, 4))
    # Two estimates of the centre: the rim's pose with its focal length (old_unc covers the
    # focal range) and the circles'.
    return _combined(rect, C_rim, c_px, rim_c, unc, old_unc, d)


def _pose_centre(pts_u, K, normal):
    """The image (undistorted px) of the centre of the circle through pts_u for the camera K,
    the conic's pose solution nearest ``normal``: (centre, frontal centre, tilt_deg, b_px,
    residual_px) or None. The frontal centre (the ellipse's own centre, the pole of the image's
    line at infinity) is where a frontal view would put it: the pose moves the centre from there
    in proportion to its tilt, which a small circle's shape resolves poorly."""
    C = fit_conic(pts_u)
    e = None if C is None else ellipse_from_conic(C)
    poses = [] if e is None else circle_poses(C, K)
    if not poses:
        return None
    p = max(poses, key=lambda o: float(o["normal"] @ normal))
    c = apply_h(np.linalg.inv(p["H_circle_from_img"]), [[0.0, 0.0]])[0]
    resid = float(np.sqrt(np.mean(ellipse_distance(e, pts_u) ** 2)))
    return c, np.array(e[:2]), float(p["tilt_deg"]), float(e[3]), resid, p["normal"]


def _tilt_noise_term(r, n_pts):
    """How far (undistorted px) the noise of the circle's tilt moves its centre: the whole
    shift from the frontal centre scaled by tilt noise / tilt, as the rim path reckons it
    (0.2 px systematic edge error + residual / sqrt(points) in the ellipse's shape)."""
    c, c_front, tilt_deg, b_px, resid, _ = r
    sig = 0.2 + resid / math.sqrt(max(n_pts, 1))
    th = math.radians(tilt_deg)
    dth = min(math.sqrt(2 * sig / max(b_px, 1.0)), sig / max(b_px * math.sin(th), 1e-9))
    return float(np.hypot(*(c - c_front))) * min(1.0, dth / max(th, 1e-9))


def _concentric_with_camera(rect, use, d) -> ConcentricFit:
    """A rim-only view WITH a camera file: each nodal circle's own pose (its conic and the
    camera's K, the solution nearest the rim's normal) puts the plate centre's image where that
    circle's centre is, wherever the rim's edge was pulled (sand heaped on a clamped rim, a
    shadow): the rim enters only through the pose choice. Per circle, a delete-a-sector
    jackknife (8 sectors) gives its error; the circles' inverse-variance mean (its spread
    scaled up when the circles disagree beyond their errors), a 0.3 px systematic ridge bias
    and PHYSICAL_OFFSET_OVER_A of the radius give the circles' uncertainty. Combined with the
    rim's centre as without a camera (inverse variance when within 2 sigma of it)."""
    cam = rect.camera
    K = np.asarray(cam.K, float)
    R = float(rect.radius)
    C_rim = _rim_conic_u(rect)
    H_old = rect.H_plate_from_img
    c0 = np.asarray(rect.center_mm, float)
    rim_c = apply_h(np.linalg.inv(H_old), [c0])[0]
    rim_poses = circle_poses(C_rim, K)
    if not rim_poses:
        return ConcentricFit(None, "the rim's conic gives no pose", d)
    # The rim's pose as the rectification has it: the solution whose centre is its centre.
    n_rim = min(rim_poses, key=lambda o: float(np.hypot(*(apply_h(np.linalg.inv(o["H_circle_from_img"]),
                                                                  [[0.0, 0.0]])[0] - rim_c))))["normal"]
    if rect.details.get("frontal"):
        n_rim = np.array([0.0, 0.0, 1.0])
    cs, vs, angs = [], [], []
    for c in use:
        q = undistort_px(c.points_px, cam)
        r0 = _pose_centre(q, K, n_rim)
        if r0 is None:
            continue
        sect = np.floor(_angles(c) / (np.pi / 4)) % 8
        reps = [r for k in range(8) if np.sum(sect != k) >= 12
                for r in [_pose_centre(q[sect != k], K, n_rim)] if r is not None]
        if len(reps) < 6:
            continue
        # A circle whose own plane is poorly fixed by its ridge (ragged ridges in noise read
        # 5-25 deg off the rim's on near-frontal bench photos) would carry that tilt into its
        # centre: the normal's jackknife spread must be small.
        nr = np.asarray([r[5] for r in reps])
        n_sd = math.degrees(math.sqrt((len(nr) - 1) / len(nr) * float(np.sum((nr - nr.mean(axis=0)) ** 2))))
        angs.append(round(n_sd, 2))
        if n_sd > MAX_NORMAL_SD_DEG:
            continue
        reps_mm = apply_h(H_old, [r[0] for r in reps])
        var = (len(reps_mm) - 1) / len(reps_mm) * float(np.sum((reps_mm - reps_mm.mean(axis=0)) ** 2))
        # Near frontal a circle's own tilt is noise: its share of the centre's error (mm).
        tilt_mm = _tilt_noise_term(r0, len(q)) * R / float(rect.plate_radius_px)
        cs.append(apply_h(H_old, [r0[0]])[0])
        vs.append(max(var + tilt_mm ** 2, 1e-12))
    d["normal_sd_deg"] = angs
    if not cs:
        return ConcentricFit(None, f"no circle's own plane fixed within {MAX_NORMAL_SD_DEG} deg", d)
    cs, w = np.asarray(cs), 1.0 / np.asarray(vs)
    c_mm = (w[:, None] * cs).sum(axis=0) / w.sum()
    line_var = 1.0 / w.sum()
    if len(cs) > 1:
        # Circles that disagree beyond their own errors (mode splitting, a bad ridge): the
        # spread counts.
        chi2 = float(np.sum(w * np.sum((cs - c_mm) ** 2, axis=1))) / (2 * (len(cs) - 1))
        line_var *= max(1.0, chi2)
    per_px = R / float(rect.plate_radius_px)
    sys_term = 0.3 * per_px
    phys_term = PHYSICAL_OFFSET_OVER_A * R
    unc = math.sqrt(line_var + sys_term ** 2 + phys_term ** 2)
    old_unc = float(rect.details.get("centre_uncertainty_mm") or 0.0)
    shift = float(np.hypot(*(c_mm - c0)))
    c_px = apply_h(np.linalg.inv(H_old), [c_mm])[0]
    d.update(method="circle poses (camera)", shift=round(shift, 4), centre_uncertainty=round(unc, 4),
             centre_uncertainty_parts={"circles": round(math.sqrt(line_var), 4), "ridge": round(sys_term, 4),
                                       "physical": round(phys_term, 4)},
             rim_centre_uncertainty=round(old_unc, 4),
             centre_px=[round(float(v), 2) for v in distort_px([c_px], cam)[0]],
             rim_centre_px=[round(float(v), 2) for v in rect.plate_center_px],
             radii_over_a=[round(c.radius_over_a, 4) for c in use])
    if shift > 2.0 * math.hypot(unc, old_unc):
        return ConcentricFit(None, f"the circles' centre is {shift:.3g} from the rim's "
                                   f"(> 2 x {math.hypot(unc, old_unc):.3g})", d)
    return _combined(rect, C_rim, c_px, rim_c, unc, old_unc, d)


def _combined(rect, C_rim, c_px, rim_c, unc, old_unc, d) -> ConcentricFit:
    """Inverse-variance mean of the circles' centre and the rim's (undistorted px); the centre
    fixes the rectification (its polar is the vanishing line)."""
    w_new = 1.0 if not old_unc > 0 else old_unc ** 2 / (old_unc ** 2 + unc ** 2)
    c_f = w_new * np.asarray(c_px) + (1.0 - w_new) * np.asarray(rim_c)
    H = _aligned_frame(rect, C_rim, C_rim @ np.array([c_f[0], c_f[1], 1.0]))
    if H is None:
        return ConcentricFit(None, "the combined centre gives no rectification", d)
    unc_f = unc if not old_unc > 0 else 1.0 / math.sqrt(1.0 / unc ** 2 + 1.0 / old_unc ** 2)
    d.update(weight=round(w_new, 4))
    det = dict(rect.details)
    det.update(centre_from="concentric circles", concentric=d, centre_uncertainty_mm=unc_f,
               centre_uncertainty_rim_mm=old_unc, pose_ambiguous=False)
    new = finish(replace(rect, H_plate_from_img=H, plate_center_px=None, plate_radius_px=None, details=det))
    return ConcentricFit(new, None, d)
