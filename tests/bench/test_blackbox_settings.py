"""The harder black box is real: the task's ``shadows=True`` makes the house's lights cast
shadows (they are stored with castshadow="false") and ``msaa=N`` turns on N× MSAA."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import mjembodied

HOUSE = str(Path(__file__).resolve().parents[2] / "tests" / "env" / "fixtures" / "tiny_house")


def _first_view(**kw):
    env = mjembodied.load("eqa", house=HOUSE, seed=0, spawn_steps=4, image_size=64, **kw)
    try:
        rgb = np.asarray(env.reset().observation["rgb"], np.int16)
        model = env.physics.model.ptr
        return rgb, int(model.vis.quality.offsamples), model.light_castshadow.copy()
    finally:
        env.close()


def test_msaa_and_shadows_change_the_render():
    plain, samples, cast = _first_view()
    assert samples == 0 and not cast.any()
    msaa, samples, _ = _first_view(msaa=4)
    assert samples == 4
    edges = np.abs(msaa - plain).max(-1) > 0
    assert 0 < edges.mean() < 0.3          # anti-aliasing touches edges, not the whole view
    shadow, samples, cast = _first_view(msaa=4, shadows=True)
    assert cast.all()
    assert (np.abs(shadow - msaa).max(-1) > 0).any()   # something is in shadow now
    with pytest.raises(ValueError, match="msaa"):
        mjembodied.load("eqa", house=HOUSE, msaa=-1, image_size=32)
