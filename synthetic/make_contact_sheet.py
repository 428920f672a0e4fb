"""Render 20 random scenes and tile them into docs/contact-sheet.png (reproducible: fixed seeds).

    /work/venv/bin/python synthetic/make_contact_sheet.py [OUT.png] [--size 1200x900]
"""
from __future__ import annotations

import sys
from pathlib import Path

import cv2
import numpy as np

from chladni_vision import _atomic
from chladni_vision.synthetic import random_scene, render


def main(argv):
    out = Path(argv[0]) if argv and not argv[0].startswith("--") else \
        Path(__file__).resolve().parents[1] / "docs" / "contact-sheet.png"
    size = (1200, 900)
    if "--size" in argv:
        w, h = argv[argv.index("--size") + 1].split("x")
        size = (int(w), int(h))
    tiles = []
    tw, th = 256, 192
    for i in range(20):
        sc = random_scene(np.random.default_rng(1000 + i), image_size=size, tilt_deg=(0, 50),
                          superposition_p=0.1, board_p=0.1)
        r = render(sc, i)
        img = r.decoded()
        h, w = img.shape[:2]
        s = min(tw / w, th / h)
        small = cv2.resize(img, (int(round(w * s)), int(round(h * s))), interpolation=cv2.INTER_AREA)
        tile = np.full((th, tw, 3), 255, np.uint8)
        y0, x0 = (th - small.shape[0]) // 2, (tw - small.shape[1]) // 2
        tile[y0:y0 + small.shape[0], x0:x0 + small.shape[1]] = small
        tiles.append(tile)
        print(f"{i:2d} {sc.model} ({sc.m},{sc.n}) {sc.plate_look} {sc.sand.particles} "
              f"tilt {sc.pose.tilt_deg:.0f} grains {sc.sand.n_grains} {r.timings_s['total']:.2f}s")
    rows = [np.hstack(tiles[k:k + 5]) for k in range(0, 20, 5)]
    sheet = np.vstack(rows)
    ok, buf = cv2.imencode(".png", sheet, [cv2.IMWRITE_PNG_COMPRESSION, 9])
    _atomic.write_bytes(out, buf.tobytes())
    print(out)


if __name__ == "__main__":
    main(sys.argv[1:])
