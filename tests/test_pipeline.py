"""analyse() end to end on renders from chladni_vision.synthetic (small 1600 x 1200 photos)."""
from __future__ import annotations

import functools
import json

import cv2
import numpy as np
import pytest

from chladni_vision import analyse
from chladni_vision.errors import FormatError, UnreadableError
from chladni_vision.pipeline import run_stages
from chladni_vision.result import Result

SIZE = (1600, 1200)
# The simply supported plate and the clamped membrane share their nodal radii to < 0.006 a and
# only differ in how n is counted (interior circles vs Bessel zeros): either reading is right.
TWINS = {"clamped-membrane": "simply-supported-plate", "simply-supported-plate": "clamped-membrane"}


@functools.lru_cache(maxsize=None)
def _render(model, m, n, tilt=0.0, k1=-0.04, noise=1.0, grains=40000, width=0.03, markers=True,
            hub=None, seed=0, phi=17.0, particles="nodes", superposition=None):
    from chladni_vision.synthetic import Degradations, Pose, Sand, Scene, Superposition, default_camera, \
        default_rig, render

    sc = Scene(model=model, m=m, n=n, phi_deg=phi, hub_ratio=hub,
               rig=default_rig(150.0) if markers else default_rig(150.0, n_tags=0),
               camera=default_camera(SIZE, dist=(k1, 0.0, 0.0, 0.0, 0.0)),
               pose=Pose(tilt_deg=tilt, tilt_azimuth_deg=30.0, roll_deg=8.0),
               sand=Sand(n_grains=grains, line_width_over_a=width, particles=particles),
               superposition=None if superposition is None else Superposition(*superposition),
               degrade=Degradations(noise=noise))
    return render(sc, seed=seed)


def _decode(rend, flags=cv2.IMREAD_GRAYSCALE):
    return cv2.imdecode(np.frombuffer(rend.jpeg, np.uint8), flags)


def _label_ok(res, model, m, n):
    if (res.m, res.n) == (m, n):
        return True
    twin = TWINS.get(model)
    if twin and res.model == twin:  # same pattern, the twin's convention
        return res.m == m and res.n == (n - 1 if model == "clamped-membrane" else n + 1)
    return False


def _check_geometry(res, truth, rend, *, radius_tol=0.01, angle_tol=2.0, centre_tol_px=3.0,
                    absolute_angles=True):
    """absolute_angles=False: the rim alone fixes no orientation of the plate frame, so the
    diameters are compared after the best common rotation (their spacing is still checked)."""
    assert res.nodal_diameters == truth["m"]
    assert res.nodal_circles == truth["nodal_circles"]
    np.testing.assert_allclose(res.circle_radii_over_a, truth["circle_radii_over_a"], atol=radius_tol)
    if truth["m"]:
        got = np.asarray(res.diameter_angles_deg, float)
        want = np.asarray(truth["diameter_angles_deg"], float)
        if not absolute_angles:
            # rotate so that the first measured diameter sits on its nearest true one
            d0 = (got[0] - want + 90.0) % 180.0 - 90.0
            got = got - d0[np.argmin(np.abs(d0))]
        d = got[:, None] - want[None, :]
        err = np.abs((d + 90.0) % 180.0 - 90.0).min(axis=0)
        assert err.max() < angle_tol, (res.diameter_angles_deg, truth["diameter_angles_deg"])
    c = np.asarray(res.plate["center_px"]) - np.asarray(truth["plate"]["center_px"])
    assert np.hypot(*c) < centre_tol_px
    assert res.plate["radius_px"] == pytest.approx(truth["plate"]["radius_px"], abs=centre_tol_px)


CASES = [
    # model, m, n, render options
    ("clamped-membrane", 2, 3, {}),
    ("clamped-membrane", 0, 3, {"tilt": 20.0}),
    ("clamped-plate", 3, 1, {"tilt": 15.0, "noise": 3.0}),
    ("clamped-plate", 1, 2, {}),
    ("simply-supported-plate", 4, 2, {"tilt": 10.0}),
    ("free-membrane", 1, 2, {"tilt": 25.0, "k1": -0.1}),
    ("free-plate", 2, 1, {}),
    ("free-plate", 5, 2, {"tilt": 30.0, "grains": 15000, "width": 0.045, "noise": 4.0}),
    ("centre-held-plate", 6, 1, {"hub": 0.05}),
    ("centre-held-plate", 4, 2, {"tilt": 20.0, "noise": 3.0}),
]


@pytest.mark.slow
@pytest.mark.parametrize("model,m,n,opts", CASES, ids=[f"{c[0]}-{c[1]}{c[2]}-{i}" for i, c in enumerate(CASES)])
def test_mode_geometry_and_label(model, m, n, opts):
    rend = _render(model, m, n, **opts)
    res = analyse(_decode(rend), rig=rend.rig, camera=rend.camera)
    assert res.status == "ok", res.error
    _check_geometry(res, rend.truth, rend)
    assert _label_ok(res, model, m, n), (res.model, res.m, res.n, res.alternatives)
    if model in ("free-plate", "centre-held-plate"):
        assert res.model in ("free-plate", "centre-held-plate")  # named as a free-edge plate
    if model in TWINS:
        # The twins share their radii; the clamp ring round a membrane (none on a simply
        # supported plate) tells them apart.
        assert res.details["ring"]["present"] is model.endswith("membrane")
        assert (res.model, res.m, res.n) == (model, m, n)
    assert res.rectification["method"] == "markers" and res.rectification["markers_used"] >= 2
    assert res.particles == "nodes"


@pytest.mark.slow
def test_rim_only_no_markers():
    """The clamped rim's own sand band pulls its traced edge (65 % of the rim traced): the rim
    alone put the centre 7.7 px (2.3 mm) off. The nodal circle, concentric with the rim and
    clear of that band, puts it back (0.97 px); 3 px is 0.9 mm here, inside issue 3's 1 mm."""
    rend = _render("clamped-plate", 2, 2, tilt=15.0, markers=False)
    res = analyse(_decode(rend), rig=rend.rig, camera=rend.camera)
    assert res.status == "ok", res.error
    assert res.rectification["method"] == "rim"
    assert res.details["concentric"]["used"], res.details["concentric"]
    _check_geometry(res, rend.truth, rend, centre_tol_px=3.0, absolute_angles=False)
    assert (res.m, res.n, res.model) == (2, 2, "clamped-plate")


@pytest.mark.slow
def test_json_fields_exactly_as_the_contract(tmp_path):
    rend = _render("clamped-membrane", 2, 3)
    photo = tmp_path / "case000.jpg"
    photo.write_bytes(rend.jpeg)
    from chladni_vision.formats import save_camera, save_rig

    save_rig(rend.rig, tmp_path / "case000.rig.json")
    save_camera(rend.camera, tmp_path / "case000.camera.json")
    res = analyse(str(photo), rig=str(tmp_path / "case000.rig.json"), camera=str(tmp_path / "case000.camera.json"))
    d = json.loads(json.dumps(res.to_dict(), allow_nan=False))
    for key in ("file", "status", "m", "n", "nodal_diameters", "nodal_circles", "diameter_angles_deg",
                "circle_radii_over_a", "model", "confidence", "alternatives", "plate", "rectification",
                "particles"):
        assert key in d
    assert d["file"] == "case000.jpg" and d["status"] == "ok" and "error" not in d
    assert set(d["plate"]) == {"shape", "center_px", "radius_px", "radius_mm"}
    assert d["plate"]["radius_mm"] == 150.0
    assert set(d["rectification"]) >= {"method", "markers_used", "residual_mm"}
    assert all(set(a) == {"model", "m", "n", "score"} for a in d["alternatives"])
    assert all(0.0 <= a < 180.0 for a in d["diameter_angles_deg"])
    assert 0.0 <= d["confidence"] <= 1.0
    assert set(d["details"]["timings_ms"]) >= {"read", "rectify", "top_view", "segment", "geometry",
                                                "identify", "total"}
    assert Result.from_dict(d).to_dict()["m"] == d["m"]


@pytest.mark.slow
def test_stages_are_exposed_and_overlay_draws(tmp_path):
    from chladni_vision.overlay import MEASURED, draw_overlay, save_overlay

    rend = _render("clamped-membrane", 2, 3)
    st = run_stages(_decode(rend), rig=rend.rig, camera=rend.camera)
    assert st.rect and st.top.image.shape[0] == st.top.image.shape[1]
    assert st.sand and st.geometry and st.identification
    img = draw_overlay(st)
    assert img.ndim == 3 and img.dtype == np.uint8 and img.shape[0] == st.top.image.shape[0]
    # The top-view half carries the measured circle in its colour where the circle is.
    top = img[:, img.shape[1] - st.top.image.shape[1]:]
    r = st.result.circle_radii_over_a[0] * st.top.radius_px
    cx, cy = st.top.center_px
    t = np.deg2rad(np.arange(0, 360, 7) + 3.0)
    px = top[np.round(cy + r * np.sin(t)).astype(int), np.round(cx + r * np.cos(t)).astype(int)]
    hit = np.all(np.abs(px.astype(int) - MEASURED) < 60, axis=1)
    assert hit.mean() > 0.5
    out = tmp_path / "ov.png"
    save_overlay(out, img)
    assert cv2.imread(str(out)).shape == img.shape
    # The same from a Result and the photo file (how batch and the CLI draw it).
    photo = tmp_path / "p.jpg"
    photo.write_bytes(rend.jpeg)
    img2 = draw_overlay(st.result, str(photo))
    assert img2.shape[0] == img.shape[0]


@pytest.mark.slow
def test_blank_plate_is_no_pattern():
    rend = _render("free-plate", 2, 1, grains=0)
    res = analyse(_decode(rend), rig=rend.rig, camera=rend.camera)
    assert res.status in ("no_pattern", "not_a_single_mode") and res.error
    assert res.m is None and res.confidence < 0.3
    assert res.plate is not None and res.rectification["method"] == "markers"


@pytest.mark.slow
def test_superposition_is_not_a_confident_single_mode():
    rend = _render("clamped-plate", 2, 2, superposition=(3, 1, 0.8, 40.0, 0.0))
    res = analyse(_decode(rend), rig=rend.rig, camera=rend.camera)
    assert res.status != "ok" or res.confidence < 0.6


def test_camera_not_a_scaling_of_the_photo_is_an_error():
    from chladni_vision.synthetic import default_camera

    img = np.zeros((1000, 1600), np.uint8)
    with pytest.raises(FormatError, match="image_size"):
        analyse(img, camera=default_camera((1600, 1200)))


def test_unreadable_photo_raises(tmp_path):
    p = tmp_path / "broken.jpg"
    p.write_bytes(b"\xff\xd8\xff\xe0 not really a jpeg")
    with pytest.raises(UnreadableError):
        analyse(str(p))


def test_square_plate_rig_is_not_circular():
    from chladni_vision.formats import Plate, Rig

    rig = Rig(Plate("square", None, (0.0, 0.0), 300.0, 300.0))
    res = analyse(np.full((600, 800), 90, np.uint8), rig=rig)
    assert res.status == "not_circular" and res.error and not res


@pytest.mark.parametrize("kind", ["flat", "noise", "gradient"])
def test_photo_without_a_plate_is_no_plate(kind):
    """No rig, nothing plate-like: no elliptic rim and no straight-edged outline -> no_plate."""
    rng = np.random.default_rng(3)
    img = {"flat": np.full((600, 800), 128, np.uint8),
           "noise": rng.normal(120, 8, (600, 800)).clip(0, 255).astype(np.uint8),
           "gradient": np.tile(np.linspace(40, 210, 800), (600, 1)).astype(np.uint8)}[kind]
    res = analyse(img)
    assert res.status == "no_plate" and res.error and res.m is None and res.confidence == 0.0
    assert res.to_dict()["error"] == res.error


@pytest.mark.real
def test_photo_cropped_to_a_square_plate_says_what_to_do(real_dir):
    """The real square-plate photos are cropped to the plate: no rim and no outline are left.
    The status is honest (no circular plate found) and the error says how to take the photo."""
    photo = real_dir / "square-plate-photos" / "data_1.jpg"
    if not photo.exists():
        pytest.skip("square-plate photos not available")
    res = analyse(str(photo))
    assert res.status in ("no_plate", "not_circular") and res.m is None and res.confidence == 0.0
    assert "margin" in res.error and "markers" in res.error


def test_square_outline_without_a_rig_is_not_circular():
    """No rig: a bright square plate on a dark table (tilted a little, with a nodal cross) has
    straight edges and no circular rim -> not_circular, not no_plate."""
    img = np.full((600, 800), 60, np.uint8)
    quad = np.array([[230, 90], [590, 120], [570, 500], [210, 470]], np.int32)
    cv2.fillConvexPoly(img, quad, 200)
    cv2.line(img, (400, 105), (390, 485), 90, 6)
    cv2.line(img, (220, 280), (580, 310), 90, 6)
    img = cv2.GaussianBlur(img, (0, 0), 1.5)
    res = analyse(img)
    assert res.status == "not_circular" and "straight" in res.error and res.m is None


def test_straight_edges_finds_a_squares_sides():
    from chladni_vision.pipeline import _has_corner, straight_edges

    img = np.full((600, 800), 60, np.uint8)
    cv2.rectangle(img, (200, 100), (600, 500), 200, -1)
    segs = straight_edges(img)
    assert _has_corner(segs)
    # Every segment lies on one of the square's sides (within 3 px, photo px).
    on_side = (np.abs(segs[:, [0, 2]] - 200).max(1) < 3) | (np.abs(segs[:, [0, 2]] - 600).max(1) < 3) \
        | (np.abs(segs[:, [1, 3]] - 100).max(1) < 3) | (np.abs(segs[:, [1, 3]] - 500).max(1) < 3)
    assert on_side.all()
    assert len(straight_edges(np.full((600, 800), 128, np.uint8))) == 0


def test_circular_rig_without_a_rim_found_is_no_plate():
    from chladni_vision.formats import Plate, Rig

    res = analyse(np.full((600, 800), 128, np.uint8), rig=Rig(Plate("circle", 150.0)))
    assert res.status == "no_plate" and res.error


def test_exif_focal_length_reaches_the_rim_fit(tmp_path):
    """No camera file, a photo path with EXIF FocalLengthIn35mmFilm: rectify gets f in px from it."""
    from PIL import Image

    rend = _render("free-plate", 2, 1, tilt=20.0, markers=False)
    exif = Image.Exif()
    exif.get_ifd(0x8769)[0xA405] = 26                    # 26 mm equivalent (a phone's main camera)
    p = tmp_path / "phone.jpg"
    Image.fromarray(_decode(rend)).save(p, quality=95, exif=exif)
    st = run_stages(str(p))
    f_expect = 26 * np.hypot(*SIZE) / np.hypot(36.0, 24.0)
    assert st.result.details["focal_px_exif"] == pytest.approx(f_expect, abs=0.5)
    assert st.rect and st.rect.method == "rim", st.rect.reason
    # The rim fit used it (it allows +-5 % about the given value) and the mode is found.
    assert st.rect.details["focal_source"] == "given"
    assert abs(st.rect.details["focal_px"] / f_expect - 1) <= 0.05 + 1e-9
    assert st.result.status == "ok" and (st.result.m, st.result.n) == (2, 1)


@functools.lru_cache(maxsize=None)
def _render_spokes(m, seed, motion_px):
    """A centre-held plate with m thin diameters of beige sand on black steel, motion-blurred
    (the grains smear into smooth lines) and crossed by a specular streak."""
    from chladni_vision.synthetic import Degradations, Look, Pose, Sand, Scene, default_camera, \
        default_rig, render

    sc = Scene(model="centre-held-plate", m=m, n=0, phi_deg=11.0, rig=default_rig(150.0),
               camera=default_camera(SIZE), pose=Pose(tilt_deg=6.0, tilt_azimuth_deg=40.0),
               sand=Sand(n_grains=15000, line_width_over_a=0.016, colour="beige"),
               look=Look(plate="black-steel", table="green-mat", clutter=0),
               degrade=Degradations(motion_px=motion_px, motion_angle_deg=126.0, glare=0.2,
                                    streaks=1, noise=1.3, jpeg_quality=60))
    return render(sc, seed=seed)


@pytest.mark.slow
@pytest.mark.parametrize("m", [2, 3])
@pytest.mark.parametrize("seed", [3, 4])
def test_smooth_sand_diameters_are_not_glare(m, seed):
    """Sand diameters smeared by motion blur are smooth, straight and bright like a specular
    streak; they pass through the centre, and must survive the streak removal. Pure-diameter
    modes (m, 0) also exercise identify's pattern check on a label won across twin models."""
    rend = _render_spokes(m, seed, 6.0)
    res = analyse(_decode(rend), rig=rend.rig, camera=rend.camera)
    assert res.status == "ok", res.error
    assert res.nodal_diameters == m
    assert (res.m, res.n) == (m, 0)
    d = np.asarray(res.diameter_angles_deg)[:, None] - np.asarray(rend.truth["diameter_angles_deg"])[None, :]
    assert np.abs((d + 90.0) % 180.0 - 90.0).min(axis=0).max() < 1.0


def test_no_contrast_on_one_side_reads_the_other_brightness_with_a_capped_confidence(monkeypatch):
    """Segmentation that finds no contrast on the side it took for the sand (powder covering a
    plate with its nodal lines bare, or a misjudged brightness) is read once more with the other
    brightness; the answer is a second guess, its confidence at most BRIGHTNESS_RETRY_CONFIDENCE."""
    import chladni_vision.segment as S
    from chladni_vision import pipeline as P
    from sandbed import sand_top_view

    img, c, R, truth = sand_top_view("clamped-plate", 3, 1, 20.0, size=520, n_grains=30000, seed=4)
    real = S.segment
    calls = []

    def first_side_blank(image, center_px, radius_px, **kw):
        calls.append(kw.get("sand_brighter"))
        if kw.get("sand_brighter") is None:      # the first reading: "brighter sand", no contrast
            out = real(image, center_px, radius_px, **kw)
            H, W = image.shape[:2]
            return S._empty(H, W, out.plate_mask, "no sand found on the plate (no contrast above the noise)",
                            {**out.details, "sand_brighter": False})
        return real(image, center_px, radius_px, **kw)

    monkeypatch.setattr(S, "segment", first_side_blank)
    res = P.run_stages(img).result
    assert calls[:2] == [None, True]
    assert res.details["segment"].get("brightness_retry") is True
    assert res.status == "ok" and (res.m, res.nodal_circles) == (3, len(truth["circles"]))
    assert 0.0 < res.confidence <= P.BRIGHTNESS_RETRY_CONFIDENCE
