"""A small, independent test bed for segment/geometry: top views of sand on a plate.

Deliberately simpler than chladni_vision.synthetic (and not sharing its code): grains drawn with
a density exp(-(d / w)^2) of the distance d ~ |u| / |grad u| to the nodal set of the physics mode,
splatted as small dots, on a plate with uneven light, vignetting, noise and JPEG. Used to test
the analysis against a second generator; the renderer-based tests use chladni_vision.synthetic.
"""
from __future__ import annotations

import numpy as np

from chladni_vision import physics


def sand_top_view(model="clamped-membrane", m=2, n=3, phi_deg=10.0, *, size=520, radius_px=None,
                  particles="nodes", line_width_over_a=0.03, n_grains=25000, stray=0.05,
                  noise=3.0, vignetting=0.3, gradient=0.2, plate_level=45.0, sand_level=210.0,
                  jpeg_quality=90, center_offset_px=(0.0, 0.0), glare=0.0, colour=None,
                  seed=0):
    """Render a top view. Returns (image uint8 grey or BGR, center_px, radius_px, truth dict).

    truth: circles (interior radii over a), diameters (angles deg), mode.
    colour: None for grey, else ((b, g, r) plate, (b, g, r) sand) in 0..255.
    """
    import cv2

    rng = np.random.default_rng(seed)
    mode = physics.get_mode(model, m, n)
    R = float(radius_px or 0.42 * size)
    cx = (size - 1) / 2 + center_offset_px[0]
    cy = (size - 1) / 2 + center_offset_px[1]
    G = 2 * size                       # supersampled grid
    ys, xs = (np.mgrid[:G, :G] + 0.5) / 2 - 0.5
    X, Y = (xs - cx) / R, (ys - cy) / R
    rr = np.hypot(X, Y)
    th = np.arctan2(Y, X)
    inside = rr < 1.0
    u = physics.mode_shape(mode, np.minimum(rr, 1.0), th, phi_deg)
    cell = 0.5 / R
    gy, gx = np.gradient(u, cell)
    d = np.abs(u) / (np.hypot(gx, gy) + 1e-9)
    if particles == "nodes":
        p = np.exp(-(d / (0.5 * line_width_over_a)) ** 2)
    else:
        A = np.abs(u) / np.abs(u[inside]).max()
        # light powder: mounds on every lobe's maximum
        p = np.clip(A / np.percentile(A[inside], 99), 0, 1) ** 6
    p = p * inside
    p = p.ravel() / p.sum()
    n_line = int(n_grains * (1 - stray))
    idx = rng.choice(p.size, size=n_line, p=p)
    gyx = np.column_stack(np.divmod(idx, G)).astype(float) + rng.random((n_line, 2)) - 0.5
    # strays uniformly on the plate
    n_st = n_grains - n_line
    rs = np.sqrt(rng.random(n_st)) * R * 0.99
    ts = rng.uniform(0, 2 * np.pi, n_st)
    st = np.column_stack([(cy + rs * np.sin(ts) + 0.5) * 2 - 0.5, (cx + rs * np.cos(ts) + 0.5) * 2 - 0.5])
    allp = np.vstack([gyx, st])
    canvas = np.zeros((G, G), np.float32)
    iy = np.clip(np.round(allp[:, 0]).astype(int), 0, G - 1)
    ix = np.clip(np.round(allp[:, 1]).astype(int), 0, G - 1)
    np.add.at(canvas, (iy, ix), rng.uniform(0.6, 1.4, len(allp)).astype(np.float32))
    cover = 1.0 - np.exp(-cv2.GaussianBlur(canvas, (0, 0), 1.0) * 3.0)
    cover = cv2.resize(cover, (size, size), interpolation=cv2.INTER_AREA)
    yy, xx = np.mgrid[:size, :size]
    light = (1.0 - vignetting * (((xx - cx) ** 2 + (yy - cy) ** 2) / (size * 0.7) ** 2)) \
        * (1.0 + gradient * ((xx - cx) / size))
    if glare:
        light = light + glare * np.exp(-(((xx - 0.3 * size) ** 2) / (0.08 * size) ** 2
                                         + ((yy - 0.35 * size) ** 2) / (0.2 * size) ** 2))
    r_img = np.hypot(xx - cx, yy - cy) / R
    table = np.where(r_img < 1.0, 1.0, 1.6)  # a lighter table around the plate
    if colour is None:
        img = (plate_level * table + (sand_level - plate_level) * cover * (r_img < 1)) * light
        img = img + rng.normal(0, noise, img.shape)
    else:
        pc, sc = (np.asarray(c, float) for c in colour)
        img = (pc[None, None] * table[..., None] + (sc - pc)[None, None] * (cover * (r_img < 1))[..., None]) \
            * light[..., None]
        img = img + rng.normal(0, noise, img.shape)
    img = np.clip(img, 0, 255).astype(np.uint8)
    if jpeg_quality:
        ok, buf = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, int(jpeg_quality)])
        img = cv2.imdecode(buf, cv2.IMREAD_UNCHANGED)
    truth = {"circles": list(mode.circle_radii_over_a),
             "diameters": list(physics.diameter_angles_deg(m, phi_deg)), "mode": mode}
    return img, (cx, cy), R, truth
