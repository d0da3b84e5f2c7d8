"""Material and light parameters: keys, current values, validated write-back, MJCF patch.

The same keys name a parameter for the torch proxy (``ProxyRenderer.shade(...,
materials=, lights=)``), for the live model (:func:`set_materials`, :func:`set_lights`) and
for a saved MJCF (:func:`patch_mjcf`):

- materials: ``"material:NAME"``, ``"geom:NAME"`` or a bare ``NAME`` (a material if the model
  has one of that name, else a geom — the generated houses give each object geom a material
  of its own name). Fields: ``rgba`` (3 or 4 values in [0, 1]; 3 keeps the alpha),
  ``specular``, ``shininess`` (MuJoCo's [0, 1]; OpenGL's exponent is 128 x it) and
  ``emission`` (≥ 0). A geom key takes only ``rgba`` (``model.geom_rgba``; specular,
  shininess and emission belong to its material).
  MuJoCo draws a geom with its material's rgba only while the geom's own rgba is the default
  (0.5, 0.5, 0.5, 1): a material ``rgba`` does not show on geoms with an rgba of their own.
- lights: ``"light:NAME"``, a bare light ``NAME``, an ``int`` model light id, or
  ``"headlight"`` (``model.vis.headlight``). Fields: ``diffuse``, ``ambient``, ``specular``
  (3 values ≥ 0) and ``pos``, ``dir`` (3 values in the light's body frame, like
  ``model.light_pos`` / ``light_dir``; fixed-mode lights only, not the headlight).

Values are floats, sequences, numpy arrays or torch tensors (read with ``float``).
"""

from __future__ import annotations

import dataclasses
import xml.etree.ElementTree as ET

import mujoco
import numpy as np

from mjembodied.errors import did_you_mean

MATERIAL_FIELDS = ("rgba", "specular", "shininess", "emission")
LIGHT_FIELDS = ("diffuse", "ambient", "specular", "pos", "dir")
HEADLIGHT = "headlight"
_DEFAULT_GEOM_RGBA = np.array([0.5, 0.5, 0.5, 1.0], np.float32)
_OBJ = mujoco.mjtObj


@dataclasses.dataclass(frozen=True)
class MaterialKey:
    """A resolved material key: kind "material" (id into ``mat_*``) or "geom" (``geom_*``)."""

    kind: str
    id: int
    name: str


@dataclasses.dataclass(frozen=True)
class LightKey:
    """A resolved light key: ``id`` the model light id, -1 for the headlight."""

    id: int
    name: str


def _unwrap(model_or_physics) -> mujoco.MjModel:
    from .textures import _unwrap as unwrap
    return unwrap(model_or_physics)


def _names(model, obj, n) -> list[str]:
    return [mujoco.mj_id2name(model, obj, i) or "" for i in range(n)]


def material_key(model: mujoco.MjModel, key) -> MaterialKey:
    """Resolve a materials key (see the module docstring); unknown names raise ValueError."""
    if not isinstance(key, str):
        raise ValueError(f"a materials key is a material or geom name (str), got {key!r}")
    kind, _, name = key.partition(":") if key.startswith(("material:", "geom:")) else \
        ("", "", key)
    mid = mujoco.mj_name2id(model, _OBJ.mjOBJ_MATERIAL, name)
    gid = mujoco.mj_name2id(model, _OBJ.mjOBJ_GEOM, name)
    if kind in ("", "material") and mid >= 0:
        return MaterialKey("material", int(mid), name)
    if kind in ("", "geom") and gid >= 0:
        return MaterialKey("geom", int(gid), name)
    choices = ([] if kind == "geom" else _names(model, _OBJ.mjOBJ_MATERIAL, model.nmat)) + \
        ([] if kind == "material" else _names(model, _OBJ.mjOBJ_GEOM, model.ngeom))
    what = {"material": "material", "geom": "geom"}.get(kind, "material or geom")
    hint = did_you_mean(name, [c for c in choices if c]) or \
        f"the model has {model.nmat} materials and {model.ngeom} geoms"
    raise ValueError(f"unknown {what} {name!r} in materials; {hint}")


def light_key(model: mujoco.MjModel, key) -> LightKey:
    """Resolve a lights key (see the module docstring); unknown lights raise ValueError."""
    if isinstance(key, (int, np.integer)) and not isinstance(key, bool):
        if not 0 <= int(key) < model.nlight:
            raise ValueError(f"light id {int(key)} is out of range: the model has "
                             f"{model.nlight} lights (0..{model.nlight - 1}); use "
                             f"{HEADLIGHT!r} for the headlight")
        return LightKey(int(key), mujoco.mj_id2name(model, _OBJ.mjOBJ_LIGHT, int(key)) or "")
    if not isinstance(key, str):
        raise ValueError(f"a lights key is a light name, a light id or {HEADLIGHT!r}; "
                         f"got {key!r}")
    name = key[len("light:"):] if key.startswith("light:") else key
    lid = mujoco.mj_name2id(model, _OBJ.mjOBJ_LIGHT, name)
    if lid >= 0:
        return LightKey(int(lid), name)
    if key == HEADLIGHT:
        return LightKey(-1, HEADLIGHT)
    names = [n for n in _names(model, _OBJ.mjOBJ_LIGHT, model.nlight) if n] + [HEADLIGHT]
    hint = did_you_mean(name, names) or f"the lights are {names}"
    raise ValueError(f"unknown light {name!r} in lights; {hint}")


def _values(v) -> np.ndarray:
    if hasattr(v, "detach"):
        v = v.detach().cpu().numpy()
    return np.asarray(v, dtype=np.float64).reshape(-1)


def check_material_fields(model: mujoco.MjModel, mk: MaterialKey, fields: dict) -> None:
    """Field names and shapes of one materials entry (values are checked on write-back)."""
    if not isinstance(fields, dict) or not fields:
        raise ValueError(f"materials[{mk.name!r}] must be a non-empty dict of "
                         f"{list(MATERIAL_FIELDS)}, got {fields!r}")
    for f, v in fields.items():
        if f not in MATERIAL_FIELDS:
            hint = did_you_mean(f, MATERIAL_FIELDS) or f"the fields are {list(MATERIAL_FIELDS)}"
            raise ValueError(f"materials[{mk.name!r}]: unknown field {f!r}; {hint}")
        if mk.kind == "geom" and f != "rgba":
            mat = int(model.geom_matid[mk.id])
            fix = (f"perturb its material: materials={{'material:"
                   f"{mujoco.mj_id2name(model, _OBJ.mjOBJ_MATERIAL, mat)}': ...}}"
                   if mat >= 0 else "the geom has no material; give it one in the MJCF")
            raise ValueError(f"geom {mk.name!r} has no {f} of its own; {fix}")
        n = int(np.prod(getattr(v, "shape", np.shape(v))))
        ok = n in (3, 4) if f == "rgba" else n == 1
        if not ok:
            want = "3 or 4 values" if f == "rgba" else "one value"
            raise ValueError(f"materials[{mk.name!r}][{f!r}] needs {want}, got {n}")


def check_light_fields(model: mujoco.MjModel, lk: LightKey, fields: dict) -> None:
    """Field names, shapes and which lights may move (values are checked on write-back)."""
    label = lk.name or f"light {lk.id}"
    if not isinstance(fields, dict) or not fields:
        raise ValueError(f"lights[{label!r}] must be a non-empty dict of "
                         f"{list(LIGHT_FIELDS)}, got {fields!r}")
    for f, v in fields.items():
        if f not in LIGHT_FIELDS:
            hint = did_you_mean(f, LIGHT_FIELDS) or f"the fields are {list(LIGHT_FIELDS)}"
            raise ValueError(f"lights[{label!r}]: unknown field {f!r}; {hint}")
        n = int(np.prod(getattr(v, "shape", np.shape(v))))
        if n != 3:
            raise ValueError(f"lights[{label!r}][{f!r}] needs 3 values, got {n}")
        if f in ("pos", "dir"):
            if lk.id < 0:
                raise ValueError("the headlight follows the camera: it has no pos / dir to "
                                 "perturb (perturb its diffuse / ambient / specular)")
            mode = int(model.light_mode[lk.id])
            if mode != int(mujoco.mjtCamLight.mjCAMLIGHT_FIXED):
                raise ValueError(f"light {label!r} has mode "
                                 f"{mujoco.mjtCamLight(mode).name}: only fixed-mode lights "
                                 "can have pos / dir perturbed (set mode='fixed' in the MJCF)")


def get_material(model_or_physics, key) -> dict:
    """The values MuJoCo draws for ``key``: {field: float32 array} — a material's rgba (4,),
    specular, shininess, emission (1,); a geom's drawn rgba (4,) (its material's while its
    own is the default)."""
    model = _unwrap(model_or_physics)
    mk = material_key(model, key)
    if mk.kind == "material":
        i = mk.id
        return {"rgba": model.mat_rgba[i].astype(np.float32).copy(),
                "specular": np.float32([model.mat_specular[i]]),
                "shininess": np.float32([model.mat_shininess[i]]),
                "emission": np.float32([model.mat_emission[i]])}
    mat = int(model.geom_matid[mk.id])
    rgba = model.geom_rgba[mk.id]
    if mat >= 0 and np.array_equal(rgba, _DEFAULT_GEOM_RGBA):
        rgba = model.mat_rgba[mat]
    return {"rgba": rgba.astype(np.float32).copy()}


def get_light(model_or_physics, key) -> dict:
    """Current values of light ``key``: {diffuse, ambient, specular (, pos, dir)} float32 (3,)
    (no pos / dir for the headlight)."""
    model = _unwrap(model_or_physics)
    lk = light_key(model, key)
    if lk.id < 0:
        h = model.vis.headlight
        return {f: np.asarray(getattr(h, f), np.float32).copy()
                for f in ("diffuse", "ambient", "specular")}
    return {f: np.asarray(getattr(model, f"light_{f}")[lk.id], np.float32).copy()
            for f in LIGHT_FIELDS}


def _checked_material(model, key, fields) -> tuple[MaterialKey, dict]:
    mk = material_key(model, key)
    check_material_fields(model, mk, fields)
    out = {}
    for f, v in fields.items():
        a = _values(v)
        if not np.all(np.isfinite(a)):
            raise ValueError(f"materials[{mk.name!r}][{f!r}] has non-finite values")
        lo, hi = (0.0, 1.0) if f != "emission" else (0.0, np.inf)
        if a.min() < lo or a.max() > hi:
            raise ValueError(f"materials[{mk.name!r}][{f!r}] must lie in [{lo:g}, {hi:g}], "
                             f"got range [{a.min():.4g}, {a.max():.4g}]; clip it first")
        out[f] = a
    return mk, out


def _checked_light(model, key, fields) -> tuple[LightKey, dict]:
    lk = light_key(model, key)
    check_light_fields(model, lk, fields)
    label = lk.name or f"light {lk.id}"
    out = {}
    for f, v in fields.items():
        a = _values(v)
        if not np.all(np.isfinite(a)):
            raise ValueError(f"lights[{label!r}][{f!r}] has non-finite values")
        if f in ("diffuse", "ambient", "specular") and a.min() < 0:
            raise ValueError(f"lights[{label!r}][{f!r}] must be >= 0, got {a.min():.4g}")
        if f == "dir":
            norm = float(np.linalg.norm(a))
            if norm < 1e-9:
                raise ValueError(f"lights[{label!r}]['dir'] must be a non-zero vector")
            a = a / norm
        out[f] = a
    return lk, out


def set_materials(model_or_physics, materials: dict) -> None:
    """Write ``materials`` ({key: {field: value}}) into the model (``mat_*`` / ``geom_rgba``).

    Everything is validated before anything changes. The next ``mjv_updateScene`` (every
    render) draws the new values: nothing needs uploading. A geom rgba equal to MuJoCo's
    default (0.5, 0.5, 0.5, 1) on a geom with a material is nudged by one float32 step in
    red, since MuJoCo would draw the material's rgba instead.
    """
    model = _unwrap(model_or_physics)
    checked = [_checked_material(model, k, v) for k, v in (materials or {}).items()]
    for mk, fields in checked:
        for f, a in fields.items():
            if f == "rgba":
                table = model.mat_rgba if mk.kind == "material" else model.geom_rgba
                rgba = table[mk.id].copy()
                rgba[:a.size] = a
                if mk.kind == "geom" and model.geom_matid[mk.id] >= 0 and \
                        np.array_equal(rgba.astype(np.float32), _DEFAULT_GEOM_RGBA):
                    rgba[0] = np.nextafter(np.float32(0.5), np.float32(1))
                table[mk.id] = rgba
            else:
                getattr(model, f"mat_{f}")[mk.id] = a[0]


def set_lights(model_or_physics, lights: dict) -> None:
    """Write ``lights`` ({key: {field: value}}) into the model (``light_*``, the headlight in
    ``model.vis.headlight``); ``dir`` is normalised. Validated before anything changes."""
    model = _unwrap(model_or_physics)
    checked = [_checked_light(model, k, v) for k, v in (lights or {}).items()]
    for lk, fields in checked:
        for f, a in fields.items():
            if lk.id < 0:
                setattr(model.vis.headlight, f, a)
            else:
                getattr(model, f"light_{f}")[lk.id] = a


def _fmt(values) -> str:
    return " ".join(f"{float(v):.9g}" for v in np.asarray(values, np.float32).reshape(-1))


def _element(root: ET.Element, tag: str, name: str, what: str) -> ET.Element:
    for el in root.iter(tag):
        if el.get("name") == name:
            return el
    raise ValueError(f"the MJCF has no <{tag} name={name!r}>: {what} can only be saved into "
                     "the MJCF that defines it (objects of the house, not the robot's)")


def patch_mjcf(root: ET.Element, model_or_physics, materials=(), lights=()) -> None:
    """Write the model's current values of the ``materials`` / ``lights`` keys (iterables
    of keys, e.g. a perturbation's dicts) into the MJCF element tree ``root`` (edited in
    place): ``<material rgba specular shininess emission>``, ``<geom rgba>``, ``<light
    diffuse ambient specular pos dir>`` and ``<visual><headlight>``. Light pos / dir are
    written in the light's body frame, as the MJCF holds them. Lights must be named."""
    model = _unwrap(model_or_physics)
    for key in materials or ():
        mk = material_key(model, key)
        if mk.kind == "material":
            el = _element(root, "material", mk.name, f"material {mk.name!r}")
            i = mk.id
            el.set("rgba", _fmt(model.mat_rgba[i]))
            el.set("specular", _fmt(model.mat_specular[i]))
            el.set("shininess", _fmt(model.mat_shininess[i]))
            el.set("emission", _fmt(model.mat_emission[i]))
        else:
            el = _element(root, "geom", mk.name, f"geom {mk.name!r}")
            el.set("rgba", _fmt(model.geom_rgba[mk.id]))
    for key in lights or ():
        lk = light_key(model, key)
        if lk.id < 0:
            vis = root.find("visual")
            if vis is None:
                vis = ET.SubElement(root, "visual")
            el = vis.find("headlight")
            if el is None:
                el = ET.SubElement(vis, "headlight")
            h = model.vis.headlight
            for f in ("diffuse", "ambient", "specular"):
                el.set(f, _fmt(getattr(h, f)))
            continue
        if not lk.name:
            raise ValueError(f"light {lk.id} has no name: name it in the MJCF to save its "
                             "perturbation")
        el = _element(root, "light", lk.name, f"light {lk.name!r}")
        for f in LIGHT_FIELDS:
            el.set(f, _fmt(getattr(model, f"light_{f}")[lk.id]))


__all__ = ["MATERIAL_FIELDS", "LIGHT_FIELDS", "HEADLIGHT", "MaterialKey", "LightKey",
           "material_key", "light_key", "check_material_fields", "check_light_fields",
           "get_material", "get_light", "set_materials", "set_lights", "patch_mjcf"]
