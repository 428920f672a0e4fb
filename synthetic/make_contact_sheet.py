"""Render 20 random scenes and tile them into docs/contact-sheet.png (reproducible: fixed seeds).

    /work/venv/bin/python synthetic/make_contact_sheet.py [OUT.png] [--size 1200x900]

Scenes come from random_scene over its default looks (dark sand, continuous bands, wear,
hard light, motion, phone processing, ...), two of them square plates. The sheet is stored
as a 256-colour dithered PNG to stay near 1 MB.
"""
from __future__ import annotations

import io
import sys
from pathlib import Path

import cv2
import numpy as np

from chladni_vision import _atomic
from chladni_vision.synthetic import random_scene, render

TILE = (320, 240)
SQUARES = (6, 17)  # tiles showing square plates (rectangular-membrane)


def main(argv):
    out = Path(argv[0]) if argv and not argv[0].startswith("--") else \
        Path(__file__).resolve().parents[1] / "docs" / "contact-sheet.png"
    size = (1200, 900)
    if "--size" in argv:
        w, h = argv[argv.index("--size") + 1].split("x")
        size = (int(w), int(h))
    tiles = []
    tw, th = TILE
    for i in range(20):
        extra = {"models": ("rectangular-membrane",), "m": (1, 4), "n": (1, 4)} if i in SQUARES else {}
        sc = random_scene(np.random.default_rng(2000 + i), image_size=size, tilt_deg=(0, 50),
                          superposition_p=0.1, board_p=0.1, **extra)
        r = render(sc, i)
        img = r.decoded()
        h, w = img.shape[:2]
        s = min(tw / w, th / h)
        small = cv2.resize(img, (int(round(w * s)), int(round(h * s))), interpolation=cv2.INTER_AREA)
        tile = np.full((th, tw, 3), 255, np.uint8)
        y0, x0 = (th - small.shape[0]) // 2, (tw - small.shape[1]) // 2
        tile[y0:y0 + small.shape[0], x0:x0 + small.shape[1]] = small
        tiles.append(tile)
        d = sc.degrade
        print(f"{i:2d} {sc.model} ({sc.m},{sc.n}) {sc.plate_look} {sc.sand.colour} {sc.sand.particles} "
              f"tilt {sc.pose.tilt_deg:.0f} grains {sc.sand.n_grains} band {sc.sand.continuous:.1f} "
              f"wear {sc.look.wear:.1f} hard {d.hard_light:.1f} phone {d.phone:.1f} motion {d.motion_px:.1f} "
              f"sup {'-' if sc.superposition is None else (sc.superposition.m, sc.superposition.n)} "
              f"{r.timings_s['total']:.2f}s")
    rows = [np.hstack(tiles[k:k + 5]) for k in range(0, 20, 5)]
    sheet = np.vstack(rows)
    from PIL import Image

    pal = Image.fromarray(sheet[..., ::-1]).quantize(256, method=Image.Quantize.MEDIANCUT,
                                                     dither=Image.Dither.FLOYDSTEINBERG)
    buf = io.BytesIO()
    pal.save(buf, format="PNG", optimize=True)
    _atomic.write_bytes(out, buf.getvalue())
    print(out, f"{len(buf.getvalue()) / 1e6:.2f} MB")


if __name__ == "__main__":
    main(sys.argv[1:])
