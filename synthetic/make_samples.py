"""Render the photos in samples/ (reproducible; 5 MB at most in all).

    /work/venv/bin/python synthetic/make_samples.py [OUT_DIR] [--only STEM ...]
"""
from __future__ import annotations

import sys
from pathlib import Path

from chladni_vision.synthetic import (Degradations, Look, Pose, Sand, Scene, default_camera, render,
                                      write)

SAMPLES = {
    # stem: (scene, seed, format)
    "clean": (Scene(model="clamped-membrane", m=2, n=3, phi_deg=20.0, camera=default_camera((2000, 1500)),
                    pose=Pose(tilt_deg=8.0, tilt_azimuth_deg=250.0, roll_deg=4.0),
                    sand=Sand(n_grains=60000, grain_mm=0.45),
                    degrade=Degradations(noise=0.8, jpeg_quality=90)), 1, "jpg"),
    "tilted": (Scene(model="free-plate", m=3, n=1, phi_deg=-10.0,
                     camera=default_camera((2000, 1500), dist=(-0.08, 0.02, 0.0, 0.0, 0.0)),
                     pose=Pose(tilt_deg=45.0, tilt_azimuth_deg=120.0, roll_deg=30.0, fill=0.7),
                     look=Look(plate="black-steel", table="grey-bench"),
                     sand=Sand(n_grains=50000, colour="beige"),
                     degrade=Degradations(noise=1.5, glare=0.3, defocus_px=0.8, jpeg_quality=88)), 2, "jpg"),
    "sparse": (Scene(model="clamped-plate", m=1, n=2, phi_deg=70.0, camera=default_camera((2000, 1500)),
                     pose=Pose(tilt_deg=15.0, tilt_azimuth_deg=30.0, roll_deg=-12.0),
                     look=Look(plate="black-steel", table="dark-cloth"),
                     sand=Sand(n_grains=6000, stray_fraction=0.18, settling=0.7, grain_mm=0.5),
                     degrade=Degradations(noise=3.0, light_gradient=0.35, vignetting=0.4,
                                          jpeg_quality=85)), 3, "jpg"),
    "powder": (Scene(model="clamped-membrane", m=3, n=2, phi_deg=5.0, camera=default_camera((2000, 1500)),
                     pose=Pose(tilt_deg=20.0, tilt_azimuth_deg=300.0, roll_deg=8.0),
                     sand=Sand(particles="antinodes", n_grains=150000, grain_mm=0.12),
                     degrade=Degradations(noise=1.0, jpeg_quality=90)), 4, "jpg"),
    "raw": (Scene(model="centre-held-plate", m=4, n=1, phi_deg=0.0, camera=default_camera((1024, 768)),
                  pose=Pose(tilt_deg=12.0, tilt_azimuth_deg=80.0, roll_deg=-5.0),
                  look=Look(plate="brushed-aluminium", table="wood"),
                  sand=Sand(n_grains=40000, colour="black"),
                  degrade=Degradations(noise=1.2, glare=0.3, streaks=1)), 5, "dng"),
    "rim-only": (Scene(model="simply-supported-plate", m=0, n=2, rig=None, camera=default_camera((1200, 900)),
                       pose=Pose(tilt_deg=25.0, tilt_azimuth_deg=200.0, fill=0.75),
                       look=Look(plate="black-steel", table="wood"),
                       sand=Sand(n_grains=30000, colour="white"),
                       degrade=Degradations(noise=1.0, jpeg_quality=88)), 6, "jpg"),
    # A phone snapshot of pepper on a white drum head: dark sand, noise reduction, halos, JPEG 68.
    "phone-dark": (Scene(model="clamped-membrane", m=1, n=2, phi_deg=40.0, camera=default_camera((2000, 1500)),
                         pose=Pose(tilt_deg=18.0, tilt_azimuth_deg=140.0, roll_deg=-20.0),
                         look=Look(plate="drum-white", table="wood", wear=0.4),
                         sand=Sand(n_grains=50000, colour="pepper", grain_mm=0.35, continuous=0.5),
                         degrade=Degradations(noise=2.5, motion_px=2.5, motion_angle_deg=60.0, hard_light=0.6,
                                              light_angle_deg=300.0, phone=0.9, sharpen=0.0,
                                              jpeg_quality=68)), 7, "jpg"),
    # A black square plate with a centre bolt (rectangular membrane (3, 2)): not circular.
    "square": (Scene(model="rectangular-membrane", m=3, n=2, camera=default_camera((2000, 1500)),
                     pose=Pose(tilt_deg=10.0, tilt_azimuth_deg=20.0, roll_deg=3.0),
                     look=Look(plate="black-steel", table="grey-bench", centre_bolt=True, ring_mm=0.0),
                     sand=Sand(n_grains=45000, colour="white", stray_fraction=0.15, grain_mm=0.45),
                     degrade=Degradations(noise=1.5, jpeg_quality=85)), 8, "jpg"),
}


def main(argv):
    """make_samples.py [OUT_DIR] [--only STEM ...]: render all samples, or only the named ones."""
    only = None
    if "--only" in argv:
        i = argv.index("--only")
        only, argv = set(argv[i + 1:]), argv[:i]
    out = Path(argv[0]) if argv else Path(__file__).resolve().parents[1] / "samples"
    total = 0
    for stem, (scene, seed, fmt) in SAMPLES.items():
        if only is not None and stem not in only:
            continue
        paths = write(render(scene, seed), out, stem, fmt)
        size = sum(Path(p).stat().st_size for p in paths.values())
        total += size
        print(f"{paths['photo']}  {size / 1e6:.2f} MB")
    print(f"total {total / 1e6:.2f} MB")


if __name__ == "__main__":
    main(sys.argv[1:])
