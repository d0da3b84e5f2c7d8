import mujoco
import numpy as np
import pytest

from mjembodied.render import Renderer, get_texture, save_scene, set_texture, texture_names


def test_get_texture_layout(scene):
    _, model, _ = scene
    assert set(texture_names(model)) == {"tex_a", "tex_b", "tex_floor", "tex_mesh"}
    tex = get_texture(model, "tex_a")
    assert tex.shape == (32, 32, 3) and tex.dtype == np.float32
    assert 0.0 <= tex.min() and tex.max() <= 1.0 and tex.std() > 0.1


def test_write_changes_only_pixels_of_geoms_using_it(scene):
    _, model, data = scene
    with Renderer(model, 96, 128) as r:
        before = r.render(data, "cam")
        seg = r.render(data, "cam", "segmentation")
        set_texture(model, "tex_a", np.full((32, 32, 3), 0.5, np.float32))
        after = r.render(data, "cam")
    changed = (before != after).any(axis=2)
    box_a = seg == model.geom("box_a").id
    assert changed.sum() > 0.5 * box_a.sum()
    # Only box_a's pixels change (one-pixel rim allowed for edge antialiasing-free rasterisation)
    assert not (changed & ~box_a).any()


def test_write_reaches_dm_control_physics(scene):
    from dm_control import mujoco as dm_mujoco

    xml, _, _ = scene
    physics = dm_mujoco.Physics.from_xml_path(str(xml))
    try:
        before = physics.render(64, 64, camera_id="cam")
        tex = get_texture(physics, "tex_b")
        set_texture(physics, "tex_b", 1.0 - tex)
        after = physics.render(64, 64, camera_id="cam")
        assert (before != after).any()
        assert np.allclose(get_texture(physics.model.ptr, "tex_b"), 1.0 - tex, atol=1 / 255)
    finally:
        physics.free()


@pytest.mark.parametrize("name, array, message", [
    ("tex_aa", np.zeros((32, 32, 3)), "did you mean 'tex_a'"),
    ("tex_a", np.zeros((16, 32, 3)), r"shape \(32, 32, 3\)"),
    ("tex_a", np.full((32, 32, 3), np.nan), "non-finite"),
    ("tex_a", np.full((32, 32, 3), 1.5), r"\[0, 1\]"),
    ("tex_a", -np.ones((32, 32, 3)), r"\[0, 1\]"),
])
def test_bad_writes_raise_and_change_nothing(scene, name, array, message):
    _, model, _ = scene
    snapshot = model.tex_data.copy()
    with pytest.raises(ValueError, match=message):
        set_texture(model, name, array)
    assert np.array_equal(model.tex_data, snapshot)


def test_png_round_trip_is_pixel_identical(scene, tmp_path):
    xml, model, data = scene
    rng = np.random.default_rng(1)
    set_texture(model, "tex_a", rng.random((32, 32, 3)))
    set_texture(model, "tex_mesh", rng.random((16, 16, 3)))
    out = save_scene(xml, model, tmp_path / "saved")
    reloaded = mujoco.MjModel.from_xml_path(str(out))
    data2 = mujoco.MjData(reloaded)
    mujoco.mj_forward(reloaded, data2)
    with Renderer(model, 96, 128) as r1, Renderer(reloaded, 96, 128) as r2:
        assert np.array_equal(r1.render(data, "cam"), r2.render(data2, "cam"))
    assert np.array_equal(reloaded.tex_data, model.tex_data)
    assert (tmp_path / "saved" / "house.json").is_file()
    assert not list((tmp_path / "saved").rglob(".*"))  # no temp files left behind


def test_jpeg_save_is_lossy_but_loads(scene, tmp_path):
    xml, model, _ = scene
    set_texture(model, "tex_a", np.random.default_rng(2).random((32, 32, 3)))
    out_hi = save_scene(xml, model, tmp_path / "q95", image_format="jpeg", quality=95)
    out_lo = save_scene(xml, model, tmp_path / "q10", image_format="jpeg", quality=10)
    errs = []
    for out in (out_hi, out_lo):
        reloaded = mujoco.MjModel.from_xml_path(str(out))
        errs.append(np.abs(get_texture(reloaded, "tex_a") - get_texture(model, "tex_a")).mean())
    assert 0 < errs[0] < errs[1]


def test_save_refuses_paths_outside_scene(scene_dir, tmp_path):
    xml = scene_dir / "scene.xml"
    (tmp_path / "secret.obj").write_text((scene_dir / "assets/meshes/quad.obj").read_text())
    xml.write_text(xml.read_text().replace('file="quad.obj"', 'file="../../../secret.obj"'))
    model = mujoco.MjModel.from_xml_path(str(xml))
    with pytest.raises(ValueError, match="outside the scene folder"):
        save_scene(xml, model, tmp_path / "out")
    with pytest.raises(ValueError, match="image_format"):
        save_scene(xml, model, tmp_path / "out2", image_format="bmp")
