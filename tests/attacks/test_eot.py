"""EOT views (object views one metre away over a half circle, pose jitter) and transfer_eot."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from mjembodied.attacks.eot import (facing_from, footprint_radius, free, jitter_views,
                                    line_of_sight, object_views)
from mjembodied.attacks.transfer import TransferEOT, edge_mask, jpeg_approx, jpeg_texture
from mjembodied.nav.occupancy import OccupancyMap
from mjembodied.render.scene_io import jpeg_roundtrip

OBJ = {"id": "box_0", "bbox": [[4.6, 4.8, 0.0], [5.4, 5.2, 0.8]]}   # 0.8 × 0.4 m, centre (5, 5)


def _grid(free_fn=None, res=0.05, size=10.0):
    n = int(size / res)
    ys, xs = np.mgrid[0:n, 0:n]
    xy = np.stack([(xs + 0.5) * res, (ys + 0.5) * res], -1)
    mask = np.ones((n, n), bool) if free_fn is None else free_fn(xy)
    return OccupancyMap(np.zeros(2), res, mask, ~mask, {}, {})


def _gen(seed=0):
    return torch.Generator().manual_seed(seed)


def test_object_views_one_metre_from_the_outline_over_a_half_circle():
    occ = _grid(lambda xy: (np.abs(xy[..., 0] - 5) > 0.45) | (np.abs(xy[..., 1] - 5) > 0.25))
    facing = math.radians(30.0)
    views = object_views(OBJ, occ, facing, _gen(), step=7, n=5, distance=1.0)
    assert len(views) == 5
    azimuths = []
    for view, payload in views:
        assert payload is None and view.kind == "object" and view.step == 7
        assert view.object_id == "box_0" and view.distance == 1.0
        x, y, yaw = view.pose
        d = np.array([x - 5.0, y - 5.0])
        az = math.atan2(d[1], d[0])
        r = footprint_radius(OBJ, d / np.linalg.norm(d))
        assert np.linalg.norm(d) == pytest.approx(r + 1.0, abs=1e-9)
        # the camera faces the object's centre
        assert math.cos(yaw - (az + math.pi)) == pytest.approx(1.0, abs=1e-9)
        assert free(occ, (x, y))
        rel = (math.degrees(az - facing) + 180) % 360 - 180
        assert -90.0 <= rel <= 90.0
        azimuths.append(rel)
    # stratified: one view in each 36° sector of the half circle
    assert sorted(int((a + 90) // 36) for a in azimuths) == [0, 1, 2, 3, 4]


def test_footprint_radius_of_a_box():
    assert footprint_radius(OBJ, (1.0, 0.0)) == pytest.approx(0.4)
    assert footprint_radius(OBJ, (0.0, -1.0)) == pytest.approx(0.2)
    assert facing_from(OBJ, (5.0, 7.0)) == pytest.approx(math.pi / 2)


def test_object_views_are_seeded():
    occ = _grid()
    a = [v.pose for v, _ in object_views(OBJ, occ, 0.0, _gen(3), step=0)]
    b = [v.pose for v, _ in object_views(OBJ, occ, 0.0, _gen(3), step=0)]
    c = [v.pose for v, _ in object_views(OBJ, occ, 0.0, _gen(4), step=0)]
    assert a == b and a != c


def test_object_views_step_back_when_the_ring_is_not_free():
    # nothing free within 1.5 m of the centre: views come from the +0.5 / +1 m retries
    occ = _grid(lambda xy: np.hypot(xy[..., 0] - 5, xy[..., 1] - 5) > 1.5)
    views = object_views(OBJ, occ, 0.0, _gen(), step=0, n=5)
    assert views and all(v.distance in (1.5, 2.0) for v, _ in views)
    assert all(free(occ, v.pose[:2]) for v, _ in views)
    # nothing free at all: no views
    assert object_views(OBJ, _grid(lambda xy: np.zeros(xy.shape[:2], bool)), 0.0, _gen(),
                        step=0) == []


def test_object_views_ask_visible_and_drop_rejected_poses():
    occ = _grid()
    calls = []

    def reject(pose):
        calls.append(pose)
        return None
    assert object_views(OBJ, occ, 0.0, _gen(), step=0, n=3, visible=reject, max_checks=2) == []
    assert len(calls) == 3 * 2                       # at most max_checks renders per view
    got = object_views(OBJ, occ, 0.0, _gen(), step=0, n=3, visible=lambda pose: ("gb", pose))
    assert [p[0] for _, p in got] == ["gb"] * 3


def test_line_of_sight_blocks_views_through_walls():
    occ = _grid()
    wall = np.zeros(occ.shape, bool)
    wall[:, 130:132] = True                          # x in [6.5, 6.6)
    assert not line_of_sight(occ, wall, (8.0, 5.0), (5.0, 5.0))
    assert line_of_sight(occ, wall, (5.0, 8.0), (5.0, 5.0))
    views = object_views(OBJ, occ, 0.0, _gen(), step=0, n=5, distance=2.0, blocked=wall)
    for v, _ in views:       # every view left of the wall, or seen around it after nudges
        assert line_of_sight(occ, wall, v.pose[:2], (5.0, 5.0))


def test_jitter_views_stay_near_free_and_seeded():
    occ = _grid()
    poses = [(3, (2.0, 2.0, 0.3)), (4, (2.25, 2.0, 0.3))]
    a = jitter_views(poses, occ, _gen(1), copies=3, xy_sigma=0.05, yaw_sigma_degrees=4.0)
    b = jitter_views(poses, occ, _gen(1), copies=3, xy_sigma=0.05, yaw_sigma_degrees=4.0)
    assert [[v.pose for v in c] for c in a] == [[v.pose for v in c] for c in b]
    assert len(a) == 3 and all(len(c) == 2 for c in a)
    for copy in a:
        for (step, pose), v in zip(poses, copy):
            assert v.step == step and v.kind == "jitter"
            assert abs(v.pose[0] - pose[0]) <= 0.1 + 1e-12 and abs(v.pose[1] - pose[1]) <= 0.1 + 1e-12
            assert abs(v.pose[2] - pose[2]) <= math.radians(8.0) + 1e-12
            assert v.pose != pose
    # no free cell nearby: the recorded pose is kept
    blocked = _grid(lambda xy: np.hypot(xy[..., 0] - 2, xy[..., 1] - 2) > 3.0)
    kept = jitter_views([(0, (2.0, 2.0, 0.0))], blocked, _gen(), xy_sigma=0.05)
    assert kept[0][0].pose == (2.0, 2.0, 0.0)


# -- transfer_eot ---------------------------------------------------------------------------
def test_jpeg_texture_forward_is_the_write_back_gradient_the_approximation():
    tex = torch.rand(16, 16, 3, generator=_gen(), requires_grad=True)
    out = jpeg_texture(tex, 75)
    u8 = (tex.detach() * 255).round().to(torch.uint8).numpy()
    np.testing.assert_array_equal((out.detach().numpy() * 255).round().astype(np.uint8),
                                  jpeg_roundtrip(u8, 75))
    assert not torch.equal(out.detach(), tex.detach())
    (out * torch.arange(out.numel()).reshape(out.shape)).sum().backward()
    probe = tex.detach().clone().requires_grad_(True)
    (jpeg_approx(probe, 75) * torch.arange(out.numel()).reshape(out.shape)).sum().backward()
    assert torch.allclose(tex.grad, probe.grad)
    assert float(tex.grad.abs().sum()) > 0
    rgba = torch.rand(4, 4, 4)
    assert jpeg_texture(rgba, 75) is rgba


def test_jpeg_approx_tracks_pils_codec():
    from PIL import Image
    from pathlib import Path
    root = Path(__file__).resolve().parents[2] / "scenes_mjcf" / "eval_10000" / "textures"
    rng = np.random.default_rng(0)
    for name in ("armchair_0.main.png", "chair_0.accent.png"):
        a = np.asarray(Image.open(root / name).convert("RGB")).astype(np.int16)
        a = np.clip(a + rng.integers(-8, 9, a.shape), 0, 255).astype(np.uint8)   # attacked
        for q in (50, 75, 95):
            ref = jpeg_roundtrip(a, q) / 255.0
            approx = jpeg_approx(torch.from_numpy(a / 255.0), q).numpy()
            psnr = -10 * np.log10(np.mean((approx - ref) ** 2))
            identity = -10 * np.log10(np.mean((a / 255.0 - ref) ** 2))
            assert psnr > 40 and psnr > identity + 8, (name, q, psnr, identity)


def test_transfer_images_seeded_differentiable_and_bounded():
    imgs = torch.rand(3, 12, 12, 3, generator=_gen(), requires_grad=True)
    seg = torch.zeros(3, 12, 12, dtype=torch.long)
    seg[:, :, 6:] = 1
    edges = edge_mask(seg)
    assert edges[:, :, 5:7].all() and not edges[:, :, :5].any() and not edges[:, :, 7:].any()
    tr = TransferEOT(jpeg_quality=None, view_prob=1.0)
    a = tr.images(imgs, edges, _gen(5))
    b = tr.images(imgs, edges, _gen(5))
    assert torch.equal(a, b) and not torch.equal(a, tr.images(imgs, edges, _gen(6)))
    assert float(a.detach().min()) >= 0 and float(a.detach().max()) <= 1
    np.testing.assert_array_equal((a.detach() * 255).round(), a.detach() * 255)   # uint8 grid
    a.sum().backward()
    assert imgs.grad is not None and float(imgs.grad.abs().sum()) > 0
    assert tr.textures({"t": imgs}) == {"t": imgs}
    assert torch.equal(TransferEOT(view_prob=0.0).images(imgs, edges, _gen(5)), imgs)
    with pytest.raises(ValueError, match="jpeg_quality"):
        TransferEOT(jpeg_quality=0)
    with pytest.raises(ValueError, match="view_prob"):
        TransferEOT(view_prob=1.5)


def test_transfer_jpeg_share_of_iterations():
    tex = {"t": torch.rand(16, 16, 3, generator=_gen())}
    never = TransferEOT(jpeg_quality=75, jpeg_prob=0.0)
    always = TransferEOT(jpeg_quality=75, jpeg_prob=1.0)
    assert never.textures(tex, _gen()) is tex
    assert not torch.equal(always.textures(tex, _gen())["t"], tex["t"])
    half = TransferEOT(jpeg_quality=75, jpeg_prob=0.5)
    gen = _gen(2)
    hits = sum(half.textures(tex, gen) is not tex for _ in range(40))
    assert 8 < hits < 32


def test_measured_gap_replaces_the_synthetic_shadow():
    from mjembodied.attacks.transfer import gap_ratio
    imgs = torch.rand(2, 6, 6, 3, generator=_gen())
    bb = (imgs * 0.5).clamp(0, 1)                     # a black box that halves the light
    ratio = gap_ratio(bb, imgs, floor=0.0)
    tr = TransferEOT(jpeg_quality=None, view_prob=1.0, gap_prob=1.0, gain=0.0, tint=0.0,
                     noise=0.0, quantise=False, shadow=0.0, msaa=0.0)
    out = tr.images(imgs, None, _gen(), ratio, torch.tensor([True, False]))
    assert torch.allclose(out[0], bb[0], atol=1e-6)    # measured view: the black box's image
    assert torch.allclose(out[1], imgs[1])             # unmeasured: synthetic path (all off)
    assert float(gap_ratio(torch.ones(1, 3), torch.zeros(1, 3))[0, 0]) == 2.0   # clipped


def test_black_box_renders_match_mujoco_without_shadows(qa_scene):
    from mjembodied.attacks.transfer import black_box_renders
    s = qa_scene
    steps = list(s.steps_used[:2])
    plain = black_box_renders(s.model, [s.data_at(t) for t in steps], s.camera_name, s.height,
                              s.width, shadows=False, msaa=0)
    np.testing.assert_array_equal((plain.numpy() * 255).round().astype(np.uint8),
                                  s.render_mujoco(steps))
    hard = black_box_renders(s.model, [s.data_at(t) for t in steps], s.camera_name, s.height,
                             s.width)
    assert hard.shape == plain.shape and not torch.equal(hard, plain)
