"""Generated houses over many seeds: structure, mapping, UVs, overlap, rules, reachability, views."""

from __future__ import annotations

import collections

import pytest

import houses_checks as hc

CHECKS = [hc.check_structure, hc.check_mapping, hc.check_uvs, hc.check_boxes_and_overlap,
          hc.check_support_and_rules, hc.check_sizes, hc.check_connected]


@pytest.mark.parametrize("check", CHECKS, ids=lambda c: c.__name__)
def test_fast_seeds(built_fast, check):
    for b in built_fast:
        check(b)


def test_room_views_show_room_objects(built_fast):
    for b in built_fast[:6]:
        hc.check_room_views(b)


def test_colors_visibly_true(built_fast):
    matched = judged = 0
    bad = []
    for b in built_fast[:6]:
        m, j, bb = hc.check_colors(b)
        matched, judged, bad = matched + m, judged + j, bad + bb
    assert judged >= 40, judged
    assert matched / judged >= 0.95, f"{matched}/{judged} colours true; wrong: {bad[:10]}"


def test_variety(built_fast):
    rooms = collections.Counter(r["type"] for b in built_fast for r in b.meta["rooms"])
    cats = {o["category"] for b in built_fast for o in b.meta["objects"]}
    colors = {o["color"] for b in built_fast for o in b.meta["objects"]}
    assert len(rooms) >= 7, rooms
    assert len(cats) >= 25, sorted(cats)
    assert len(colors) >= 8, colors
    assert {len(b.meta["rooms"]) for b in built_fast} >= {3, 8}
    # "on" and "next to" questions have answers
    ons = [o for b in built_fast for o in b.meta["objects"] if o["on"] not in ("floor", "wall")]
    assert len({o["category"] for o in ons}) >= 6
    assert sum(bool(o["next_to"]) for b in built_fast for o in b.meta["objects"]) >= 50


def test_house_folder_size(built_fast):
    for b in built_fast:
        size = sum(p.stat().st_size for p in b.folder.rglob("*") if p.is_file())
        assert size < 2.5e6, f"{b}: {size / 1e6:.2f} MB"


@pytest.mark.slow
@pytest.mark.parametrize("check", CHECKS + [hc.check_room_views], ids=lambda c: c.__name__)
def test_slow_seeds(built_slow, check):
    for b in built_slow:
        check(b)


@pytest.mark.slow
def test_slow_colors(built_slow):
    matched = judged = 0
    for b in built_slow:
        m, j, _ = hc.check_colors(b)
        matched, judged = matched + m, judged + j
    assert matched / judged >= 0.9, f"{matched}/{judged}"


def test_changing_one_object_texture_changes_only_that_object(built_fast):
    """Per-object textures: repainting one object's textures alters only its own pixels."""
    import mujoco
    import numpy as np

    from mjembodied.render import Renderer, get_texture, set_texture
    b = built_fast[1]
    model, data = b.model, b.data
    checked = 0
    with Renderer(model, 128, 128) as r:
        for cam in b.meta["cameras"][:4]:
            seg = r.render(data, cam["name"], "segmentation")
            before = r.render(data, cam["name"]).astype(int)
            visible = {int(g) for g in np.unique(seg) if g >= 0}
            for o in b.meta["objects"]:
                gids = {mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, g) for g in o["geoms"]}
                mask = np.isin(seg, list(gids))
                if mask.sum() < 100 or not gids & visible:
                    continue
                old = {t: get_texture(model, t) for t in o["textures"]}
                for t, arr in old.items():
                    set_texture(model, t, np.stack([np.ones(arr.shape[:2]), np.zeros(arr.shape[:2]),
                                                    np.ones(arr.shape[:2])], -1))
                after = r.render(data, cam["name"]).astype(int)
                for t, arr in old.items():
                    set_texture(model, t, arr)
                changed = np.abs(after - before).sum(-1) > 0
                assert changed.any() and not (changed & ~mask).any(), (b, o["id"])
                assert np.array_equal(r.render(data, cam["name"]).astype(int), before)
                checked += 1
                break
    assert checked >= 3
