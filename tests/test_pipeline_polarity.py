"""run_stages' choice between the two polarity readings: heavy sand whose rings are narrow against
their spacing is never replaced by a powder reading (segment's own ring test)."""
from __future__ import annotations

import math

import pytest

import chladni_vision.pipeline as P
from chladni_vision.segment import RING_DUTY_NODES, segment
from sandbed import sand_top_view


def test_narrow_rings_needs_two_rings_narrower_than_the_ring_test():
    assert P._narrow_rings((P.NARROW_RING_DUTY - 0.05, 3))
    assert not P._narrow_rings((RING_DUTY_NODES + 0.05, 3))     # mound rings
    # between the two rules (the independent renderer's powder rings, 0.21-0.22, and the widest
    # sand rings): segment calls it heavy sand, but the powder reading is made and compared
    assert P.NARROW_RING_DUTY < 0.21 < RING_DUTY_NODES
    assert not P._narrow_rings((0.21, 3))
    assert not P._narrow_rings((math.nan, 1))                   # one ring: no spacing
    assert not P._narrow_rings(None)                            # (powder: not measured)


def test_sand_ring_duty_of_heavy_sand_and_of_powder():
    class Top:
        def __init__(self, c, R):
            self.center_px, self.radius_px = c, R

    img, c, R, _ = sand_top_view("clamped-membrane", 0, 4, 0.0, size=400, line_width_over_a=0.05, seed=4)
    sand = segment(img, c, R, particles="nodes")
    duty, rings = P.sand_ring_duty(sand, Top(c, R))
    assert rings == 3 and duty < 0.2                       # the 3 interior circles
    img, c, R, _ = sand_top_view("free-plate", 0, 3, 0.0, size=400, particles="antinodes",
                                 n_grains=60000, seed=9)
    powder = segment(img, c, R, particles="nodes")        # (its block background, as the test sees it)
    assert not P._narrow_rings(P.sand_ring_duty(powder, Top(c, R)))


@pytest.mark.slow
@pytest.mark.parametrize("check", ["auto", "always"])
def test_heavy_sand_rings_keep_their_reading_whatever_the_powder_reading_scores(monkeypatch, check):
    """A heavy-sand m = 0 render whose reading is made doubtful and whose powder reading is made
    to win every comparison: the narrow rings keep it heavy sand ("always" still reports both
    readings, "auto" spares the second one)."""
    from test_pipeline import _decode, _render

    monkeypatch.setattr(P, "polarity_unsure", lambda sand, reading: True)
    monkeypatch.setattr(P, "better_reading", lambda first, second: second)
    rend = _render("clamped-membrane", 0, 4, width=0.045)
    st = P.run_stages(_decode(rend), rig=rend.rig, camera=rend.camera, polarity_check=check)
    res = st.result
    assert res.particles == "nodes"
    assert (res.status, res.m, res.n) == ("ok", 0, 4)
    pol = res.details["polarity"]
    assert (pol["segment"], pol["kept"]) == ("nodes", "nodes")
    assert [r["particles"] for r in pol["readings"]] == (["nodes", "antinodes"] if check == "always"
                                                         else ["nodes"])
    if check == "auto":
        assert pol["ring_duty"] < P.NARROW_RING_DUTY
