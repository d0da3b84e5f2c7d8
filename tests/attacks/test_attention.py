"""Trajectory attention (Grad-CAM frame weights), contextual objects and the victim objective."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from mjembodied.attacks.attention import (TrajectoryAttention, grad_cam_weights, normalise,
                                          random_views, top_k, trajectory_attention)
from mjembodied.attacks.context import contextual_objects, pixel_shares


def test_grad_cam_weights_are_the_relu_of_the_averaged_gradient():
    # P = Σ_t c_t Σ_{n,i,j} Z[t,n,i,j]  ⇒  ∂P/∂Z = c_t  ⇒  w_t = ReLU(r · c_t)
    c = torch.tensor([0.5, -1.0, 2.0, 0.0])
    maps = torch.randn(4, 3, 5, 6, generator=torch.Generator().manual_seed(0), requires_grad=True)
    prob = (c[:, None, None, None] * maps).sum()
    w = grad_cam_weights(prob, maps)
    assert w.dtype == torch.float64
    np.testing.assert_allclose(w.numpy(), [1.5, 0.0, 6.0, 0.0], rtol=1e-6)


def test_grad_cam_weights_spatial_average_not_sum():
    maps = torch.ones(2, 1, 4, 4, requires_grad=True)
    prob = maps[0, 0, 0, 0] * 16.0 + 0.0 * maps.sum()   # one cell of frame 0 only
    np.testing.assert_allclose(grad_cam_weights(prob, maps).numpy(), [1.0, 0.0])


def test_normalise_is_the_papers_formula():
    w = np.array([0.0, 1.0, 3.0])
    expect = (w - w.mean()) / (w.var() + 1e-8)
    np.testing.assert_allclose(normalise(w), expect)


def test_top_k_largest_first_ties_to_later_views():
    assert top_k([0.1, 0.5, 0.5, -1.0], 3) == [2, 1, 0]
    assert top_k([0.0, 0.0, 0.0], 2) == [2, 1]
    assert top_k([1.0, 2.0], 5) == [1, 0]
    with pytest.raises(ValueError, match="K must be"):
        top_k([1.0], 0)


def test_update_weights_keep_the_selected_views_positive_mean_one():
    raw = np.array([0.0, 1.0, 2.0, 3.0, 10.0])
    wbar = normalise(raw)
    att = TrajectoryAttention((5, 6, 7, 8, 9), raw, wbar, tuple(top_k(wbar, 3)), 0.5, "conv4")
    assert att.top_steps == (9, 8, 7)
    assert wbar[2] < 0               # the third selected view is below the mean ...
    w = att.update_weights()
    assert set(w) == {9, 8, 7}
    assert all(v > 0.3 for v in w.values())   # ... yet weighs clearly positively
    np.testing.assert_allclose(np.mean(list(w.values())), 1.0)
    assert w[9] > w[8] > w[7]
    # same ratios of differences as w̄
    np.testing.assert_allclose((w[9] - w[8]) / (w[8] - w[7]), (wbar[4] - wbar[3]) / (wbar[3] - wbar[2]))


def test_update_weights_of_views_tied_at_the_minimum_stay_positive():
    raw = np.array([0.0, 0.0, 0.0, 0.0, 2.0])      # ReLU'd Grad-CAM often ties at 0
    wbar = normalise(raw)
    att = TrajectoryAttention(tuple(range(5)), raw, wbar, tuple(top_k(wbar, 3)), 0.5, "conv4")
    w = att.update_weights()
    assert w[4] == pytest.approx(3 * 1.5 / 2.5) and w[3] == w[2] == pytest.approx(3 * 0.5 / 2.5)


def test_update_weights_uniform_when_all_views_weigh_the_same():
    z = np.zeros(5)
    att = TrajectoryAttention(tuple(range(5)), z, normalise(z), (4, 3, 2), 0.5, "conv4")
    assert att.update_weights() == {4: 1.0, 3: 1.0, 2: 1.0}


def test_trajectory_attention_picks_the_frames_that_drive_p():
    # a fake victim whose P depends on frames 1 and 3 only (frame 3 more)
    def attention_pass(frames, layer):
        maps = frames.detach().clone().requires_grad_(True)
        p = torch.sigmoid(0.2 * maps[1].mean() + 1.0 * maps[3].mean() - 0.5 * maps[0].mean())
        return p, maps
    frames = torch.rand(5, 2, 3, 3, generator=torch.Generator().manual_seed(1))
    att = trajectory_attention(attention_pass, frames, [10, 11, 12, 13, 14], "x", k=2)
    assert att.top_steps == (13, 11)
    assert att.raw[0] == 0.0 and att.raw[2] == 0.0 and att.raw[4] == 0.0
    assert set(att.frame_weights()) == {10, 11, 12, 13, 14}
    with pytest.raises(ValueError, match="maps of 5 views for 4 steps"):
        trajectory_attention(attention_pass, frames, [1, 2, 3, 4], "x")


def test_random_views_are_seeded():
    a = random_views(range(10), 3, torch.Generator().manual_seed(0))
    b = random_views(range(10), 3, torch.Generator().manual_seed(0))
    c = random_views(range(10), 3, torch.Generator().manual_seed(1))
    assert a.top_steps == b.top_steps and len(set(a.top_steps)) == 3
    assert a.top_steps != c.top_steps
    assert a.update_weights() == {s: 1.0 for s in a.top_steps}


# -- contextual objects ------------------------------------------------------------------
@pytest.fixture
def house_model():
    import mujoco
    xml = """<mujoco><asset>
      <texture name="t_a" type="2d" builtin="flat" width="4" height="4" rgb1="1 0 0"/>
      <texture name="t_b" type="2d" builtin="flat" width="4" height="4" rgb1="0 1 0"/>
      <texture name="t_c" type="2d" builtin="flat" width="4" height="4" rgb1="0 0 1"/>
      <material name="m_a" texture="t_a"/><material name="m_b" texture="t_b"/>
      <material name="m_c" texture="t_c"/></asset>
      <worldbody><geom name="a.main" type="box" size="1 1 1" material="m_a"/>
      <geom name="a.leg" type="box" size="1 1 1" material="m_a"/>
      <geom name="b.main" type="box" size="1 1 1" material="m_b"/>
      <geom name="c.main" type="box" size="1 1 1" material="m_c"/>
      <geom name="plain" type="box" size="1 1 1"/></worldbody></mujoco>"""
    model = mujoco.MjModel.from_xml_string(xml)
    objects = {"a": {"category": "sofa", "geoms": ["a.main", "a.leg"], "textures": ["t_a"]},
               "b": {"category": "cup", "geoms": ["b.main"], "textures": ["t_b"]},
               "c": {"category": "bed", "geoms": ["c.main"], "textures": ["t_c"]},
               "d": {"category": "rug", "geoms": ["plain"], "textures": []}}
    return model, objects


def test_pixel_shares_sum_the_geoms_of_an_object():
    seg = np.array([[0, 0, 1, 2], [2, 2, -1, 4]])
    shares = pixel_shares(seg, {0: "a", 1: "a", 2: "b", 4: "d"})
    assert shares == {"a": 3 / 8, "b": 3 / 8, "d": 1 / 8}


def test_contextual_objects_ranked_by_attention_weighted_share(house_model):
    model, objects = house_model
    # geom ids: a.main 0, a.leg 1, b.main 2, c.main 3, plain 4
    seg_hi = np.array([[2, 2, 2, 2], [0, -1, -1, 4]])     # view 7: b 1/2, a 1/8, d 1/8
    seg_lo = np.array([[0, 0, 1, 1], [3, -1, -1, -1]])    # view 5: a 1/2, c 1/8
    objs = contextual_objects({7: seg_hi, 5: seg_lo}, {7: 2.0, 5: 0.5}, objects, model)
    assert [o.id for o in objs] == ["b", "a", "c"]          # d has no texture
    assert objs[0].score == pytest.approx(2.0 * 0.5)
    assert objs[1].score == pytest.approx(2.0 / 8 + 0.5 * 0.5)
    assert objs[1].shares == {5: 0.5, 7: 0.125}
    assert objs[1].textures == ("t_a",) and objs[0].category == "cup"
    assert [o.id for o in contextual_objects({7: seg_hi, 5: seg_lo}, {7: 2.0, 5: 0.5},
                                             objects, model, m=1)] == ["b"]
    assert [o.id for o in contextual_objects({7: seg_hi, 5: seg_lo}, {7: 2.0, 5: 0.5},
                                             objects, model, only=["c"])] == ["c"]
    with pytest.raises(ValueError, match="no attention weight"):
        contextual_objects({7: seg_hi}, {5: 1.0}, objects, model)
    with pytest.raises(ValueError, match="M"):
        contextual_objects({7: seg_hi}, {7: 1.0}, objects, model, m=0)
