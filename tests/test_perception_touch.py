"""Touch: a probe pressing the skin gives a super-contact, start/end events and an OPC
contact that goes away with the press."""

from __future__ import annotations

import numpy as np
import pytest

from pps_bt.errors import ConfigurationError
from pps_bt.knowledge import OPC
from pps_bt.perception import TouchDetector
from pps_bt.pps import PeripersonalSpace
from pps_bt.sim import World, WorldConfig


@pytest.fixture(scope="module")
def world() -> World:
    w = World(WorldConfig(seed=0, eyes=False))
    yield w
    w.close()


def test_a_probe_press_starts_and_ends_a_contact(world: World, pps: PeripersonalSpace) -> None:
    world.reset()
    world.step()
    now = [0.0]
    opc = OPC(clock=lambda: now[0])
    touch = TouchDetector(pps)
    skin = pps.pose(world.link_poses())
    i = pps.layout.index("r_forearm_skin_7")
    p_taxel = skin.p_root[i]
    frames = []
    for k in range(12):  # press for 6 periods, then release
        world.set_probe(p_taxel + 0.002 * skin.n_root[i] if k < 6 else None)
        world.step()
        now[0] = world.time
        frames.append(touch.process(world.link_poses(), world.skin_pressures(), world.time))
        touch.write(opc)
        if k == 4:
            action = opc.get("touch right forearm")
            assert action.properties["verb"] == "touch"
            assert np.linalg.norm(np.asarray(action.properties["position"]) - p_taxel) < 0.03
            assert [e.name for e in opc.ask("kind == action and verb == touch")] == [
                "touch right forearm"]
    events = [e for f in frames for e in f.events]
    assert [(e.kind, e.side, e.part) for e in events] == [
        ("start", "right", "forearm"), ("end", "right", "forearm")]
    assert events[1].duration_s > 0.08
    assert np.linalg.norm(events[0].p_root - p_taxel) < 0.03
    assert any(p.tactile for p in frames[3].contacts)
    assert "touch right forearm" not in opc
    assert frames[-1].touched == {}


def test_touch_bad_input(pps: PeripersonalSpace) -> None:
    touch = TouchDetector(pps)
    with pytest.raises(ConfigurationError, match="not finite"):
        touch.process({}, {"r_forearm_skin_7": float("nan")}, 0.0)
    with pytest.raises(ConfigurationError, match="PeripersonalSpace"):
        TouchDetector(object())  # type: ignore[arg-type]
    with pytest.raises(ConfigurationError, match="release_s"):
        TouchDetector(pps, release_s=-1.0)
