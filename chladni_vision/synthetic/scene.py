"""What a synthetic photo shows: the `Scene` dataclass, its defaults, and `random_scene`.

Every parameter of a render lives in a frozen Scene (plate frame in mm, angles in degrees,
image quantities in px); ``Scene.to_dict()`` goes into the truth file and ``scene_from_dict``
reads it back, so a truth file is enough to re-render its photo.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, fields, replace

import numpy as np

from .. import formats

# Plate surfaces (albedo in linear BGR, 0..1), chosen to cover what labs, teachers and makers use.
PLATE_LOOKS = ("black-steel", "grey-steel", "brushed-aluminium", "brass", "black-rubber",
               "drum-white", "drum-clear", "white-paint", "green-paint", "spruce")
LIGHT_PLATES = ("drum-white", "brushed-aluminium", "grey-steel", "brass", "drum-clear", "white-paint",
                "spruce")
MEMBRANE_LOOKS = ("black-rubber", "drum-white", "drum-clear")
TABLES = ("wood", "grey-bench", "dark-cloth", "white-paper", "green-mat")
SAND_COLOURS = {  # linear BGR albedo
    "white": (0.80, 0.82, 0.83), "beige": (0.45, 0.62, 0.72), "salt": (0.86, 0.86, 0.86),
    "gold": (0.20, 0.50, 0.70), "red": (0.08, 0.10, 0.55), "blue": (0.55, 0.22, 0.05),
    "green": (0.12, 0.45, 0.10), "black": (0.03, 0.03, 0.035), "grey": (0.30, 0.30, 0.30),
    "pepper": (0.035, 0.04, 0.05), "coffee": (0.025, 0.045, 0.08),
}
DARK_SANDS = ("black", "pepper", "coffee")
PARTICLES = ("nodes", "antinodes")


@dataclass(frozen=True)
class Pose:
    """Where the camera is. Angles in degrees, lengths in mm, plate frame.

    tilt_deg: angle between the optical axis and the plate normal (0 = straight down);
    tilt_azimuth_deg: plate-frame direction (from +x toward +y) the camera is displaced toward;
    roll_deg: rotation of the camera about its optical axis;
    fill: at tilt 0, the rig (plate, ring, tags, board) spans this fraction of the shorter image
    side (sets the distance unless distance_mm is given);
    target_mm: the plate-plane point on the optical axis.
    """

    tilt_deg: float = 0.0
    tilt_azimuth_deg: float = 0.0
    roll_deg: float = 0.0
    fill: float = 0.85
    distance_mm: float | None = None
    target_mm: tuple[float, float] = (0.0, 0.0)


@dataclass(frozen=True)
class Sand:
    """The particles. Lengths over a are in plate radii, grain sizes in mm.

    particles: "nodes" (heavy sand that collects on nodal lines) or "antinodes" (light powder
    that gathers at the amplitude maxima); line_width_over_a: full width of a sand line;
    width_variation: relative change of that width along the lines (lognormal sigma);
    raggedness: strength of clumps and gaps (0 = smooth lines); clump_fraction: grains drawn in
    small clusters; stray_fraction: grains spread uniformly over the plate; settling: 1 = all
    moving sand reached the lines, lower leaves a haze where the amplitude is small;
    spill_fraction: grains fallen beside the plate; continuous: fraction of the line (or
    powder) sand so fine and dense that it shows as a continuous band rather than grains.
    """

    particles: str = "nodes"
    n_grains: int = 40000
    line_width_over_a: float = 0.03
    width_variation: float = 0.35
    raggedness: float = 0.6
    clump_fraction: float = 0.15
    stray_fraction: float = 0.06
    settling: float = 0.9
    spill_fraction: float = 0.01
    grain_mm: float = 0.4
    grain_size_spread: float = 0.35
    colour: str = "white"
    colour_spread: float = 0.12
    continuous: float = 0.0


@dataclass(frozen=True)
class Superposition:
    """A second mode mixed in: u = u1 + weight * u2, with a temporal phase between them.

    phase_deg = 0 is an exact superposition (one pattern); 90 degrees mixes in time (the sand
    collects where the time-averaged amplitude is smallest, so lines blur or break).
    For the degenerate partner of (m, n) use the same m, n with phi_deg = phi + 90 / m.
    """

    m: int
    n: int
    weight: float = 0.3
    phi_deg: float = 0.0
    phase_deg: float = 0.0


@dataclass(frozen=True)
class Look:
    """Surfaces and surroundings (names from PLATE_LOOKS, TABLES).

    wear: scratches, dust specks and smudges on the plate (0 = new, 1 = well used);
    centre_bolt: a bolt at the centre of a plate that is not a centre-held one (e.g. a square
    plate screwed to its driver; cosmetic: no sand on it).
    """

    plate: str = "auto"            # "auto": black-rubber for membranes, black-steel for plates
    table: str = "wood"
    clutter: int = 4               # objects lying on the table around the rig
    ring_mm: float | None = None   # clamp-ring width (membranes; None = auto, 0 = none)
    bolt_mm: float | None = None   # centre-bolt head radius (centre-held plates; None = auto)
    frame: str = "white-card"      # what the tags are printed on: white-card, wood, black-board
    wear: float = 0.0
    centre_bolt: bool = False


@dataclass(frozen=True)
class Degradations:
    """Optics, light and sensor. Lengths in px of the output image unless named otherwise.

    defocus_px: radius of the defocus disc; motion_px: length of a straight motion streak;
    vignetting: relative fall-off at the image corner; light_gradient: relative change of the
    illumination across the rig (plate frame, direction light_angle_deg); glare: peak of the
    specular highlight relative to white; streaks: number of specular streaks (tube lights);
    exposure: scene white -> fraction of the sensor's range; noise: sensor gain in ISO-like units
    (1 = clean base ISO, 8 = dim light); jpeg_quality: 1..100;
    hard_light: 0 = soft light, 1 = one low lamp (from light_angle_deg): long dark grain
    shadows, strong grain and ring shading, hard shadows on the table;
    phone: strength of a hand-held phone's processing (luma noise reduction that smears fine
    texture, chroma smoothing, strong sharpening with halos); 0 = off.
    """

    defocus_px: float = 0.0
    motion_px: float = 0.0
    motion_angle_deg: float = 0.0
    lens_blur_px: float = 0.5
    vignetting: float = 0.25
    light_gradient: float = 0.15
    light_angle_deg: float = 30.0
    glare: float = 0.0
    streaks: int = 0
    exposure: float = 0.8
    noise: float = 1.0
    white_balance_error: float = 0.0
    sharpen: float = 0.3
    jpeg_quality: int = 92
    hard_light: float = 0.0
    phone: float = 0.0


def default_camera(image_size=(4000, 3000), *, focal_over_width: float = 0.95,
                   dist=(-0.04, 0.02, 0.0, 0.0, 0.0)) -> formats.Camera:
    """A phone-like camera: fx = fy = focal_over_width * width, centred principal point."""
    w, h = int(image_size[0]), int(image_size[1])
    f = focal_over_width * w
    K = np.array([[f, 0.0, (w - 1) / 2.0], [0.0, f, (h - 1) / 2.0], [0.0, 0.0, 1.0]])
    return formats.Camera((w, h), K, np.asarray(dist, dtype=float), None, {"synthetic": True})


def default_rig(radius_mm: float = 150.0, *, n_tags: int = 4, size_mm: float | None = None,
                ids=None, margin_mm: float | None = None, height_mm: float = 0.0,
                board: formats.Board | None = None, shape: str = "circle") -> formats.Rig:
    """A square frame of AprilTag 36h11 tags around the plate (4 corners, 8 = + edge middles).

    shape "circle" (radius_mm) or "square" (side 2 radius_mm, the rectangular-membrane model).
    """
    if n_tags not in (0, 2, 3, 4, 6, 8):
        raise ValueError(f"n_tags: {n_tags} not one of 0, 2, 3, 4, 6, 8")
    s = size_mm if size_mm is not None else round(0.24 * radius_mm, 1)
    margin = margin_mm if margin_mm is not None else 0.12 * radius_mm
    c = radius_mm + margin + 0.5 * s + (0.1 * radius_mm)   # clear of a clamp ring
    corners = [(-c, -c), (c, -c), (c, c), (-c, c)]
    mids = [(0.0, -c), (c, 0.0), (0.0, c), (-c, 0.0)]
    pos = {2: [corners[0], corners[2]], 3: corners[:3], 4: corners,
           6: corners + [mids[1], mids[3]], 8: corners + mids}.get(n_tags, [])
    ids = list(ids) if ids is not None else [3, 11, 17, 29, 5, 23, 8, 41][: len(pos)]
    markers = None
    if pos:
        markers = formats.Markers("DICT_APRILTAG_36h11", float(s), float(height_mm),
                                  {int(i): (float(x), float(y)) for i, (x, y) in zip(ids, pos)})
    origin = None
    if board is not None:  # board below the plate, centred, first corner at its top-left + 1 square
        bw = board.squares_x * board.square_mm
        origin = (-0.5 * bw + board.square_mm, c + 0.5 * s + 0.1 * radius_mm + board.square_mm)
    if shape == "square":
        plate = formats.Plate("square", None, (0.0, 0.0), 2.0 * radius_mm, 2.0 * radius_mm)
    else:
        plate = formats.Plate("circle", float(radius_mm), (0.0, 0.0))
    return formats.Rig(plate, markers, board, origin)


@dataclass(frozen=True, eq=False)
class Scene:
    """Everything a render depends on (besides the seed).

    model, m, n, phi_deg (an antinodal direction of the first mode, plate frame), nu, hub_ratio:
    as chladni_vision.physics.get_mode. For "rectangular-membrane" (square plates) m, n are
    p, q and ``mix_deg`` mixes in the degenerate (q, p). rig: formats.Rig (its plate sets the
    radius), or None for a photo with no markers (rim only). camera: formats.Camera.
    """

    model: str = "clamped-membrane"
    m: int = 2
    n: int = 3
    phi_deg: float = 0.0
    nu: float = 0.3
    hub_ratio: float | None = None
    mix_deg: float = 0.0
    radius_mm: float = 150.0
    rig: formats.Rig | None | str = "default"
    camera: formats.Camera | None = None
    pose: Pose = field(default_factory=Pose)
    sand: Sand = field(default_factory=Sand)
    superposition: Superposition | None = None
    look: Look = field(default_factory=Look)
    degrade: Degradations = field(default_factory=Degradations)

    def __post_init__(self):
        if self.rig == "default":
            object.__setattr__(self, "rig", default_rig(self.radius_mm, shape="square" if self.is_square
                                                        else "circle"))
        elif isinstance(self.rig, str):
            raise ValueError(f"rig: {self.rig!r} is neither a Rig, None nor 'default'")
        if self.rig is not None:
            plate = self.rig.plate
            half = plate.radius_mm if plate.shape == "circle" else 0.5 * plate.width_mm
            if abs(half - self.radius_mm) > 1e-9:
                object.__setattr__(self, "radius_mm", float(half))
        if self.camera is None:
            object.__setattr__(self, "camera", default_camera())
        if self.sand.particles not in PARTICLES:
            raise ValueError(f"sand.particles: {self.sand.particles!r} not one of {PARTICLES}")
        if self.sand.colour not in SAND_COLOURS:
            raise ValueError(f"sand.colour: {self.sand.colour!r} not one of {tuple(SAND_COLOURS)}")
        if self.look.plate != "auto" and self.look.plate not in PLATE_LOOKS:
            raise ValueError(f"look.plate: {self.look.plate!r} not one of {PLATE_LOOKS}")
        if self.look.table not in TABLES:
            raise ValueError(f"look.table: {self.look.table!r} not one of {TABLES}")
        if not 0.0 <= self.pose.tilt_deg < 80.0:
            raise ValueError(f"pose.tilt_deg: {self.pose.tilt_deg} outside [0, 80)")
        for name, v in (("sand.continuous", self.sand.continuous), ("look.wear", self.look.wear),
                        ("degrade.hard_light", self.degrade.hard_light), ("degrade.phone", self.degrade.phone)):
            if not 0.0 <= float(v) <= 1.0:
                raise ValueError(f"{name}: {v} outside [0, 1]")
        if not 1 <= int(self.degrade.jpeg_quality) <= 100:
            raise ValueError(f"degrade.jpeg_quality: {self.degrade.jpeg_quality} outside 1..100")

    @property
    def is_square(self) -> bool:
        return self.model == "rectangular-membrane"

    @property
    def plate_look(self) -> str:
        if self.look.plate != "auto":
            return self.look.plate
        return "black-rubber" if self.model.endswith("membrane") else "black-steel"

    def replace(self, **changes) -> "Scene":
        """A copy with some top-level fields, or nested ones as 'sand__n_grains=...'."""
        nested: dict = {}
        top = {}
        for k, v in changes.items():
            if "__" in k:
                part, sub = k.split("__", 1)
                nested.setdefault(part, {})[sub] = v
            else:
                top[k] = v
        for part, subs in nested.items():
            top[part] = replace(top.get(part, getattr(self, part)), **subs)
        return replace(self, **top)

    def to_dict(self) -> dict:
        d = {}
        for f in fields(self):
            v = getattr(self, f.name)
            if f.name == "rig":
                d["rig"] = None if v is None else v.to_dict()
            elif f.name == "camera":
                d["camera"] = v.to_dict()
            elif hasattr(v, "__dataclass_fields__"):
                d[f.name] = asdict(v)
            else:
                d[f.name] = v
        return d


_PARTS = {"pose": Pose, "sand": Sand, "look": Look, "degrade": Degradations}


def scene_from_dict(d: dict) -> Scene:
    """Inverse of Scene.to_dict (the truth file's "scene")."""
    kw = {}
    for k, v in d.items():
        if k in _PARTS:
            v = dict(v)
            if k == "pose":
                v["target_mm"] = tuple(v.get("target_mm", (0.0, 0.0)))
            kw[k] = _PARTS[k](**v)
        elif k == "superposition":
            kw[k] = None if v is None else Superposition(**v)
        elif k == "rig":
            kw[k] = None if v is None else formats.load_rig(v)
        elif k == "camera":
            kw[k] = formats.load_camera(v)
        else:
            kw[k] = v
    return Scene(**kw)


# ------------------------------------------------------------------------------ random scenes

DEFAULT_RANGES = {
    "models": ("clamped-membrane", "free-membrane", "clamped-plate", "simply-supported-plate",
               "free-plate", "centre-held-plate"),
    "m": (0, 6), "n": (1, 4),                 # inclusive; n is clipped to each model's first n
    "tilt_deg": (0.0, 35.0),
    "roll_deg": (-180.0, 180.0),
    "fill": (0.7, 0.92),
    "image_size": (4000, 3000),
    "focal_over_width": (0.7, 1.3),
    "k1": (-0.12, 0.06),
    "n_tags": (4, 8),                         # choices
    "no_markers_p": 0.1,
    "height_mm": 0.0,
    "board_p": 0.0,
    "particles_antinodes_p": 0.15,
    "n_grains": (8000, 120000),               # log-uniform
    "line_width_over_a": (0.015, 0.06),       # log-uniform
    "stray_fraction": (0.01, 0.2),
    "settling": (0.6, 1.0),
    "grain_mm": (0.2, 0.6),
    "superposition_p": 0.1,
    "defocus_px": (0.0, 2.0),
    "motion_px": (0.0, 2.0),
    "noise": (0.5, 6.0),                      # log-uniform
    "glare": (0.0, 0.6),
    "vignetting": (0.0, 0.5),
    "light_gradient": (0.0, 0.4),
    "jpeg_quality": (70, 97),
    # Looks, so that the analysis cannot tune itself to one (probabilities unless a range):
    "dark_sand_p": 0.2,                       # a light plate or head with dark sand / pepper
    "continuous_p": 0.2,                      # fine dense sand shown (partly) as smooth bands
    "wear_p": 0.35,                           # scratches, dust and smudges on the plate
    "hard_light_p": 0.15,                     # one low lamp: long grain shadows, hard shading
    "strong_motion_p": 0.08,                  # a shaky hand: motion blur of strong_motion_px
    "strong_motion_px": (3.0, 8.0),
    "phone_p": 0.25,                          # phone processing: NR, halos, strong JPEG
    "phone_jpeg_quality": (45, 80),
    "degenerate_p": 0.5,                      # superposition: degenerate partner vs neighbour
    "superposition_weight": (0.1, 0.5),
    "centre_bolt_p": 0.6,                     # rectangular-membrane: a centre bolt shown
    "square_frame_p": 0.5,                    # rectangular-membrane: clamped in a frame
}


def _first_n(model: str, m: int, hub_ratio) -> int:
    if model in ("clamped-membrane", "free-membrane"):
        return 1
    if model == "free-plate" and m <= 1:
        return 1
    if model == "centre-held-plate" and hub_ratio is None and m == 1:
        return 1
    return 0


def _uniform(rng, lo_hi):
    if isinstance(lo_hi, (int, float)):
        return float(lo_hi)
    lo, hi = lo_hi
    return float(rng.uniform(lo, hi)) if hi > lo else float(lo)


def _loguniform(rng, lo_hi):
    if isinstance(lo_hi, (int, float)):
        return float(lo_hi)
    lo, hi = lo_hi
    return float(math.exp(rng.uniform(math.log(lo), math.log(hi)))) if hi > lo else float(lo)


def random_scene(rng, **ranges) -> Scene:
    """Draw a Scene from ``DEFAULT_RANGES`` updated by ``ranges`` (same keys).

    A range is (lo, hi) (inclusive integers for m, n, jpeg_quality) or a single value; keys
    ending in _p are probabilities. ``rng`` is a numpy Generator (or a seed). Colours, looks and
    tables are chosen to keep the sand visible on the plate (white sand on dark plates, dark or
    coloured sand on light ones). "rectangular-membrane" (square plates; m, n = p, q >= 1) is
    drawn only when listed in ``models``.
    """
    rng = np.random.default_rng(rng)
    unknown = set(ranges) - set(DEFAULT_RANGES)
    if unknown:
        raise ValueError(f"random_scene: unknown range(s) {sorted(unknown)}; known: {sorted(DEFAULT_RANGES)}")
    R = {**DEFAULT_RANGES, **ranges}
    models = R["models"] if not isinstance(R["models"], str) else (R["models"],)
    model = str(models[rng.integers(len(models))])
    square = model == "rectangular-membrane"
    m_lo, m_hi = (R["m"], R["m"]) if isinstance(R["m"], int) else R["m"]
    if square:
        m_lo, m_hi = max(1, m_lo), max(1, m_hi)
    m = int(rng.integers(m_lo, m_hi + 1))
    hub = None
    if model == "centre-held-plate" and rng.random() < 0.5:
        hub = float(rng.choice([0.02, 0.05, 0.1]))
    n_lo, n_hi = (R["n"], R["n"]) if isinstance(R["n"], int) else R["n"]
    n0 = 1 if square else _first_n(model, m, hub)
    n = int(rng.integers(max(n_lo, n0), max(n_hi, n0) + 1))
    radius = float(rng.choice([100.0, 120.0, 150.0, 160.0, 200.0]))
    dark_sand = rng.random() < R["dark_sand_p"]
    if square:
        plate = str(rng.choice(["black-steel", "brushed-aluminium", "brass", "white-paint", "drum-white"],
                               p=[0.5, 0.15, 0.1, 0.15, 0.1]))
    elif model.endswith("membrane"):
        plate = str(rng.choice(MEMBRANE_LOOKS, p=[0.55, 0.3, 0.15]))
        if dark_sand:
            plate = "drum-white"
    else:
        plate = str(rng.choice(["black-steel", "grey-steel", "brushed-aluminium", "brass", "white-paint",
                                "green-paint", "spruce"], p=[0.38, 0.14, 0.15, 0.12, 0.1, 0.05, 0.06]))
        if dark_sand and plate not in LIGHT_PLATES:
            plate = str(rng.choice(["white-paint", "brass", "brushed-aluminium", "spruce"]))
    light_plate = plate in LIGHT_PLATES
    if light_plate:
        very_light = plate in ("drum-white", "white-paint", "spruce", "brushed-aluminium")
        colour = str(rng.choice(["black", "pepper", "coffee", "blue", "red", "green", "white"],
                                p=[0.3, 0.2, 0.1, 0.2, 0.12, 0.08, 0.0] if very_light
                                else [0.2, 0.15, 0.1, 0.2, 0.15, 0.08, 0.12]))
        if dark_sand:
            colour = str(rng.choice(DARK_SANDS))
    else:
        colour = str(rng.choice(["white", "beige", "salt", "gold", "red", "blue"],
                                p=[0.35, 0.2, 0.15, 0.15, 0.08, 0.07]))
    antinodes = rng.random() < R["particles_antinodes_p"]
    n_grains = int(_loguniform(rng, R["n_grains"]))
    grain = _uniform(rng, R["grain_mm"])
    if antinodes:
        n_grains, grain = int(n_grains * 2.5), 0.4 * grain
    continuous = float(rng.uniform(0.4, 1.0)) if rng.random() < R["continuous_p"] else 0.0
    sand = Sand(particles="antinodes" if antinodes else "nodes", n_grains=n_grains,
                line_width_over_a=_loguniform(rng, R["line_width_over_a"]),
                width_variation=float(rng.uniform(0.1, 0.6)), raggedness=float(rng.uniform(0.2, 1.0)),
                clump_fraction=float(rng.uniform(0.0, 0.3)),
                stray_fraction=_uniform(rng, R["stray_fraction"]), settling=_uniform(rng, R["settling"]),
                spill_fraction=float(rng.uniform(0.0, 0.03)),
                grain_mm=grain, grain_size_spread=float(rng.uniform(0.2, 0.5)), colour=colour,
                colour_spread=float(rng.uniform(0.05, 0.25)), continuous=continuous)
    board = None
    if rng.random() < R["board_p"]:
        board = formats.Board(7, 5, round(0.16 * radius, 1), round(0.12 * radius, 1), "DICT_5X5_100", False)
    shape = "square" if square else "circle"
    if rng.random() < R["no_markers_p"]:
        bare = default_rig(radius, n_tags=0, board=board, shape=shape)
        rig = formats.Rig(bare.plate, None, board, bare.board_origin_mm if board is not None else None)
    else:
        choices = R["n_tags"] if not isinstance(R["n_tags"], int) else (R["n_tags"],)
        n_tags = int(rng.choice([c for c in (2, 3, 4, 6, 8) if choices[0] <= c <= choices[-1]]))
        ids = rng.choice(587, size=n_tags, replace=False)
        rig = default_rig(radius, n_tags=n_tags, ids=[int(i) for i in ids],
                          size_mm=round(float(rng.uniform(0.18, 0.3)) * radius, 1),
                          height_mm=_uniform(rng, R["height_mm"]), board=board, shape=shape)
    w, h = R["image_size"]
    if rng.random() < 0.3:
        w, h = h, w  # portrait
    k1 = _uniform(rng, R["k1"])
    camera = default_camera((w, h), focal_over_width=_uniform(rng, R["focal_over_width"]) * max(w, h) / w,
                            dist=(k1, float(rng.uniform(-0.3, 0.3)) * abs(k1), float(rng.normal(0, 2e-4)),
                                  float(rng.normal(0, 2e-4)), 0.0))
    tilt = _uniform(rng, R["tilt_deg"])
    fill = _uniform(rng, R["fill"]) * (1.0 - 0.45 * math.sin(math.radians(tilt)))
    pose = Pose(tilt_deg=tilt, tilt_azimuth_deg=float(rng.uniform(0, 360)),
                roll_deg=_uniform(rng, R["roll_deg"]), fill=fill,
                target_mm=(float(rng.normal(0, 0.05 * radius)), float(rng.normal(0, 0.05 * radius))))
    sup = None
    phi = float(rng.uniform(0, 360))
    mix = 0.0
    if rng.random() < R["superposition_p"]:
        wt = _uniform(rng, R["superposition_weight"])
        if square:
            if m != n and rng.random() < R["degenerate_p"]:   # (q, p) mixed in time
                sup = Superposition(n, m, wt, 0.0, float(rng.uniform(30, 90)))
            else:
                m2, n2 = max(1, m + int(rng.choice([-1, 1]))), n
                sup = Superposition(m2, n2, wt, 0.0, float(rng.choice([0.0, 90.0])))
        elif m > 0 and rng.random() < R["degenerate_p"]:  # the degenerate partner, mixed in time
            sup = Superposition(m, n, wt, phi + 90.0 / m, float(rng.uniform(30, 90)))
        else:
            m2 = max(0, m + int(rng.choice([-1, 1])))
            n2 = max(_first_n(model, m2, hub), n + int(rng.choice([-1, 0, 1])))
            if (m2, n2) == (m, n):
                m2 = m + 1
            sup = Superposition(m2, n2, wt, float(rng.uniform(0, 360)), float(rng.choice([0.0, 90.0])))
    if square:
        phi = 0.0
        if m != n and rng.random() < 0.3:
            mix = float(rng.uniform(5, 85))   # a mix of the degenerate (p, q), (q, p): still one mode
    ring = None
    bolt = False
    if square:
        ring = round(float(rng.uniform(0.06, 0.12)) * radius, 1) if rng.random() < R["square_frame_p"] else 0.0
        bolt = bool(rng.random() < R["centre_bolt_p"])
    wear = float(rng.uniform(0.15, 1.0)) if rng.random() < R["wear_p"] else 0.0
    look = Look(plate=plate, table=str(rng.choice(TABLES)), clutter=int(rng.integers(0, 8)),
                frame=str(rng.choice(["white-card", "wood", "black-board"], p=[0.6, 0.2, 0.2])),
                ring_mm=ring, wear=wear, centre_bolt=bolt)
    jq = R["jpeg_quality"]
    motion = _uniform(rng, R["motion_px"])
    if rng.random() < R["strong_motion_p"]:
        motion = _uniform(rng, R["strong_motion_px"])
    hard = float(rng.uniform(0.5, 1.0)) if rng.random() < R["hard_light_p"] else 0.0
    phone = float(rng.uniform(0.4, 1.0)) if rng.random() < R["phone_p"] else 0.0
    quality = int(rng.integers(jq[0], jq[1] + 1)) if not isinstance(jq, int) else jq
    if phone > 0:
        pq = R["phone_jpeg_quality"]
        quality = min(quality, int(rng.integers(pq[0], pq[1] + 1)) if not isinstance(pq, int) else pq)
    gradient = _uniform(rng, R["light_gradient"])
    deg = Degradations(defocus_px=_uniform(rng, R["defocus_px"]), motion_px=motion,
                       motion_angle_deg=float(rng.uniform(0, 180)),
                       lens_blur_px=float(rng.uniform(0.3, 0.8)),
                       vignetting=_uniform(rng, R["vignetting"]),
                       light_gradient=max(gradient, 0.3 * hard),
                       light_angle_deg=float(rng.uniform(0, 360)),
                       glare=_uniform(rng, R["glare"]) if plate not in MEMBRANE_LOOKS[:1] else 0.0,
                       streaks=int(rng.integers(0, 3)) if plate in ("brushed-aluminium", "grey-steel", "brass", "black-steel") else 0,
                       exposure=float(rng.uniform(0.6, 0.95)), noise=_loguniform(rng, R["noise"]),
                       white_balance_error=float(rng.uniform(0.0, 0.12)),
                       sharpen=0.0 if phone > 0 else float(rng.uniform(0.0, 0.8)),
                       jpeg_quality=quality, hard_light=hard, phone=phone)
    return Scene(model=model, m=m, n=n, phi_deg=phi, nu=0.3, hub_ratio=hub, mix_deg=mix, radius_mm=radius,
                 rig=rig, camera=camera, pose=pose, sand=sand, superposition=sup, look=look, degrade=deg)
