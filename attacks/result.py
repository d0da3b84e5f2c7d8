"""``AttackResult``: an attack's perturbation, its report, live write-back and the attack folder.

An attack folder is a loadable house folder (``house.xml`` + ``house.json`` + ``meshes/`` +
``textures/``; plain ``mujoco.MjModel.from_xml_path`` loads it) plus ``attack.json``. Only
what the attack changed is written (content-named PNGs, new OBJ files for shape attacks,
patched material / light values in the MJCF); everything else is hard-linked from the source
house (copied where a link cannot be made). The clean versions of the attacked textures are
kept under ``clean/`` (links) for the diff. ``AttackResult.load(folder)`` reads it back,
refusing any path in ``attack.json`` that leaves the folder.

``attack.json`` keys: ``format``, ``method``, ``params``, ``seed``, ``epsilon`` (texel L∞ in
[0, 1] units) and ``epsilon_levels`` (in uint8 steps), ``victim``, ``target``, ``episode``
(the episode record), ``objects``, ``textures`` ({name: {file, clean_file, object, shape,
max_change, changed_texels}}), ``meshes`` ({name: {file: the new OBJ, vertices: .npy of
the vertices in the source model's mesh frame, what ``apply`` writes}}), ``materials``, ``lights``,
``frame_weights``, ``loss``, ``timings`` (s per stage), ``renderer_gap``, ``evaluation``
(``{clean|attacked}.{proxy|mujoco|closed_loop}.{prediction, correct, ...}``),
``write_back`` ({image_format, quality}), ``house_xml``, ``source_house``, ``extra``.
"""

from __future__ import annotations

import copy
import dataclasses
import json
import xml.etree.ElementTree as ET
from pathlib import Path

import mujoco
import numpy as np
import torch

FORMAT = 1
ATTACK_JSON = "attack.json"


@dataclasses.dataclass
class AttackResult:
    """One attack's outcome.

    textures / clean_textures: {name: (h, w, c) uint8} attacked and clean texels of every
    texture the attack reports; mesh_vertices / clean_mesh_vertices: {mesh: (nv, 3)
    float32}; materials / lights: {key: {field: list of floats}} (keys of
    :mod:`mjembodied.render.materials`); frame_weights: per ``steps_used`` step or None;
    loss: per iteration; timings: {stage: s}; renderer_gap / evaluation: see
    :mod:`mjembodied.attacks.evaluate`; house_dir: the source house folder.
    """

    method: str
    params: dict
    seed: int
    eps: float
    victim: str
    target: str
    episode: dict
    house_dir: str
    objects: list = dataclasses.field(default_factory=list)
    textures: dict = dataclasses.field(default_factory=dict)
    clean_textures: dict = dataclasses.field(default_factory=dict)
    mesh_vertices: dict = dataclasses.field(default_factory=dict)
    clean_mesh_vertices: dict = dataclasses.field(default_factory=dict)
    materials: dict = dataclasses.field(default_factory=dict)
    lights: dict = dataclasses.field(default_factory=dict)
    clean_materials: dict = dataclasses.field(default_factory=dict)
    clean_lights: dict = dataclasses.field(default_factory=dict)
    frame_weights: object = None
    steps_used: list = dataclasses.field(default_factory=list)
    loss: list = dataclasses.field(default_factory=list)
    timings: dict = dataclasses.field(default_factory=dict)
    renderer_gap: dict = dataclasses.field(default_factory=dict)
    evaluation: dict = dataclasses.field(default_factory=dict)
    write_back: dict = dataclasses.field(default_factory=lambda: {"image_format": "png",
                                                                 "quality": None})
    extra: dict = dataclasses.field(default_factory=dict)
    folder: str | None = None

    # -- construction ----------------------------------------------------------------
    @classmethod
    def from_perturbation(cls, pert, scene, *, method, params, seed, eps, loss=(),
                          timings=None, objects=None, frame_weights=None, extra=None):
        """Result of a projected :class:`~.base.Perturbation` on ``scene``."""
        from mjembodied.render.materials import get_light, get_material
        from mjembodied.render.meshes import get_mesh_vertices
        clean = scene.clean_textures(list(pert.textures))
        tex = {n: _to_u8(x) for n, x in pert.textures.items()}
        clean_u8 = {n: _to_u8(x) for n, x in clean.items()}
        verts = {n: np.asarray(_np(v), np.float32) for n, v in pert.mesh_vertices.items()}
        clean_v = {n: get_mesh_vertices(scene.model, n) for n in verts}
        if objects is None:
            owner = scene.texture_objects()
            objects = sorted({owner[n] for n in tex if n in owner})
        if isinstance(frame_weights, dict):
            frame_weights = {str(k): float(v) for k, v in frame_weights.items()}
        elif frame_weights is not None:
            frame_weights = [float(v) for v in _np(frame_weights).reshape(-1)]
        return cls(method=method, params=dict(params), seed=int(seed), eps=float(eps),
                   victim=scene.victim_name, target=scene.target, episode=scene.record,
                   house_dir=str(scene.house_dir), objects=list(objects), textures=tex,
                   clean_textures=clean_u8, mesh_vertices=verts, clean_mesh_vertices=clean_v,
                   materials=_fields(pert.materials), lights=_fields(pert.lights),
                   clean_materials=_fields({k: get_material(scene.model, k)
                                            for k in pert.materials}),
                   clean_lights=_fields({k: {f: v for f, v in get_light(scene.model, k).items()
                                             if f in pert.lights[k]} for k in pert.lights}),
                   frame_weights=frame_weights, steps_used=list(scene.steps_used),
                   loss=[float(v) for v in loss], timings=dict(timings or {}),
                   extra=dict(extra or {}))

    # -- derived -----------------------------------------------------------------------
    @property
    def levels(self) -> int:
        """The budget in uint8 steps (floor(eps·255))."""
        return int(np.floor(self.eps * 255 + 1e-6))

    def changed_textures(self) -> list[str]:
        """Names of the reported textures whose texels differ from the clean ones."""
        return [n for n, t in self.textures.items()
                if not np.array_equal(t, self.clean_textures[n])]

    def max_change(self) -> int:
        """Largest texel change over every reported texture, in uint8 steps."""
        return max((int(np.abs(t.astype(np.int16) - self.clean_textures[n]).max())
                    for n, t in self.textures.items()), default=0)

    def texture_tensors(self) -> dict:
        """{name: (h, w, c) float32 tensor in [0, 1]} of the attacked textures."""
        return {n: torch.from_numpy(t.astype(np.float32) / 255.0) for n, t in self.textures.items()}

    def compressed(self, quality: int) -> "AttackResult":
        """A copy whose changed textures went through JPEG at ``quality``, exactly as
        ``save(..., image_format="jpeg", quality=quality)`` stores them."""
        from mjembodied.render.scene_io import jpeg_roundtrip
        out = copy.deepcopy(self)
        for n in self.changed_textures():
            out.textures[n] = jpeg_roundtrip(self.textures[n], quality)
        out.write_back = {"image_format": "jpeg", "quality": int(quality)}
        return out

    # -- write-back ----------------------------------------------------------------------
    def apply(self, model_or_physics) -> None:
        """Write the perturbation into a live ``mujoco.MjModel`` or dm_control ``Physics``:
        textures (``set_texture``) and mesh vertices are uploaded to every live render
        context of the model; material and light values are read by the next render."""
        from mjembodied.render import set_texture
        from mjembodied.render.materials import set_lights, set_materials
        from mjembodied.render.meshes import set_mesh_vertices
        self._check_fits(model_or_physics)  # all or nothing: no half-applied attack
        for name, tex in self.textures.items():
            set_texture(model_or_physics, name, tex.astype(np.float32) / 255.0)
        for name, verts in self.mesh_vertices.items():
            set_mesh_vertices(model_or_physics, name, verts)
        if self.materials:
            set_materials(model_or_physics, self.materials)
        if self.lights:
            set_lights(model_or_physics, _light_keys(self.lights))

    def _check_fits(self, model_or_physics) -> None:
        """Raise ``ValueError`` before anything is written when a texture or mesh of the
        result is missing from the model or has another shape there."""
        from mjembodied.render.meshes import get_mesh_vertices
        from mjembodied.render.textures import _unwrap, texture_id, texture_slice
        model = _unwrap(model_or_physics)
        for name, tex in self.textures.items():
            _, shape = texture_slice(model, texture_id(model, name))
            if tuple(np.shape(tex)) != shape:
                raise ValueError(f"the attack's texture {name!r} has shape {tuple(np.shape(tex))}"
                                 f", the model's {shape} (H, W, C): the attack was made for "
                                 "another house, or its texture file was replaced")
        for name, verts in self.mesh_vertices.items():
            have = get_mesh_vertices(model, name).shape
            if tuple(np.shape(verts)) != tuple(have):
                raise ValueError(f"the attack's mesh {name!r} has {np.shape(verts)} vertices, "
                                 f"the model's {tuple(have)}: the attack was made for another house")

    def restore(self, model_or_physics) -> None:
        """Put the clean textures, mesh vertices, material and light values back."""
        from mjembodied.render import set_texture
        from mjembodied.render.materials import set_lights, set_materials
        from mjembodied.render.meshes import set_mesh_vertices
        for name, tex in self.clean_textures.items():
            set_texture(model_or_physics, name, tex.astype(np.float32) / 255.0)
        for name, verts in self.clean_mesh_vertices.items():
            set_mesh_vertices(model_or_physics, name, verts)
        if self.clean_materials:
            set_materials(model_or_physics, self.clean_materials)
        if self.clean_lights:
            set_lights(model_or_physics, _light_keys(self.clean_lights))

    def save(self, out_dir, image_format: str = "png", quality: int = 95) -> Path:
        """Write the attack folder ``out_dir`` (see the module docstring); returns it.

        ``image_format="jpeg"``: the changed textures are stored JPEG-decoded at ``quality``
        (as PNG: MuJoCo 4.0.1 loads only PNG) — what compression leaves of the attack; the
        folder's ``attack.json`` records ``write_back``. A :meth:`compressed` result saved
        as PNG keeps its texels (no second compression) and its ``write_back``. Unchanged
        files are hard links.
        """
        from mjembodied.io import inside, write_atomic, write_json
        from mjembodied.render.scene_io import _link_or_copy, save_scene
        src_dir = Path(self.house_dir)
        xml = src_dir / "house.xml"
        if not xml.is_file():
            raise FileNotFoundError(f"the attacked house {src_dir} has no house.xml; the "
                                    "result can only be saved next to its source house")
        out_dir = Path(out_dir).resolve()
        if out_dir == src_dir.resolve():
            raise ValueError(f"out_dir {out_dir} is the source house folder; choose another")
        model = mujoco.MjModel.from_xml_path(str(xml))
        self.apply(model)
        changed = self.changed_textures()
        from mjembodied.render.meshes import obj_file  # content-named: MuJoCo caches by path
        mesh_files = {n: obj_file(model, n) for n in self.mesh_vertices}

        def patch(root: ET.Element, folder: Path) -> None:
            from mjembodied.render import materials as mats
            from mjembodied.render import meshes
            for name, rel in mesh_files.items():
                meshes.write_obj(model, name, inside(folder, rel, what="attack folder"))
            if mesh_files:
                meshes.patch_mjcf(root, mesh_files)
            if self.materials or self.lights:
                mats.patch_mjcf(root, model, self.materials, _light_keys(self.lights))

        fmt = image_format.lower()
        save_scene(xml, model, out_dir, fmt, quality, textures=changed, patch=patch)
        saved = mujoco.MjModel.from_xml_path(str(out_dir / "house.xml"))  # what was stored
        files = _texture_files(out_dir / "house.xml")
        from mjembodied.render import get_texture
        owner = {}
        try:
            owner = {t: o["id"] for o in json.loads((src_dir / "house.json").read_text())
                     .get("objects", []) for t in o.get("textures", [])}
        except (OSError, ValueError):
            pass
        tex_meta = {}
        for name, tex in self.textures.items():
            stored = _to_u8(get_texture(saved, name))
            clean_rel = f"clean/{name}.png"
            src_file = _texture_files(xml).get(name)
            if src_file is not None and name in changed:
                _link_or_copy(inside(src_dir, src_file, what="house folder"),
                              inside(out_dir, clean_rel, what="attack folder"))
            elif name in changed:
                _write_png(inside(out_dir, clean_rel, what="attack folder"),
                           self.clean_textures[name])
            diff = np.abs(stored.astype(np.int16) - self.clean_textures[name])
            tex_meta[name] = {
                "file": files.get(name), "clean_file": clean_rel if name in changed else None,
                "object": owner.get(name), "shape": list(tex.shape),
                "max_change": int(diff.max()), "changed_texels": int((diff > 0).any(-1).sum())}
        if fmt == "png" and self.write_back.get("image_format") == "jpeg":
            write_back = dict(self.write_back)  # compressed() already: stored as decoded
        else:
            write_back = {"image_format": "jpeg" if fmt in ("jpeg", "jpg") else "png",
                          "quality": int(quality) if fmt != "png" else None}
        mesh_meta = {}
        for name, rel in mesh_files.items():  # vertices in the SOURCE model's mesh frame
            npy = f"meshes/attacked/{name}.vertices.npy"
            verts = np.asarray(self.mesh_vertices[name], np.float32)
            write_atomic(inside(out_dir, npy, what="attack folder"),
                         lambda tmp, v=verts: np.save(open(tmp, "wb"), v, allow_pickle=False))
            mesh_meta[name] = {"file": rel, "vertices": npy}
        doc = self.to_json(tex_meta, mesh_meta, write_back, src_dir)
        write_json(out_dir / ATTACK_JSON, doc)
        self.folder = str(out_dir)
        return out_dir

    def to_json(self, tex_meta=None, mesh_files=None, write_back=None, src_dir=None) -> dict:
        """The ``attack.json`` document (texture files only when saved)."""
        if tex_meta is None:
            tex_meta = {n: {"file": None, "shape": list(t.shape),
                            "max_change": int(np.abs(t.astype(np.int16)
                                                     - self.clean_textures[n]).max())}
                        for n, t in self.textures.items()}
        return {
            "format": FORMAT, "method": self.method, "params": self.params, "seed": self.seed,
            "epsilon": self.eps, "epsilon_levels": self.levels, "victim": self.victim,
            "target": self.target, "episode": self.episode, "objects": self.objects,
            "textures": tex_meta, "meshes": dict(mesh_files or {}),
            "materials": self.materials, "lights": {str(k): v for k, v in self.lights.items()},
            "clean_materials": self.clean_materials,
            "clean_lights": {str(k): v for k, v in self.clean_lights.items()},
            "frame_weights": self.frame_weights, "steps_used": self.steps_used,
            "loss": self.loss, "timings": self.timings, "renderer_gap": self.renderer_gap,
            "evaluation": self.evaluation, "write_back": write_back or self.write_back,
            "house_xml": "house.xml", "source_house": str(src_dir or self.house_dir),
            "extra": self.extra,
        }

    @classmethod
    def load(cls, folder) -> "AttackResult":
        """Read an attack folder written by :meth:`save` (textures as stored there, i.e.
        JPEG-decoded for a JPEG write-back). Paths in ``attack.json`` that leave the folder
        are refused."""
        from mjembodied.io import inside
        folder = Path(folder).resolve()
        path = folder / ATTACK_JSON
        if not path.is_file():
            raise FileNotFoundError(f"{folder} is not an attack folder: it has no {ATTACK_JSON} "
                                    "(write one with AttackResult.save or mjembodied attack)")
        try:
            doc = json.loads(path.read_text())
        except ValueError as e:  # JSONDecodeError, UnicodeDecodeError
            raise ValueError(f"{path} is not valid JSON ({e}); the attack folder is damaged: "
                             "write it again (mjembodied attack --out DIR)") from None
        if not isinstance(doc, dict) or doc.get("format") != FORMAT:
            found = doc.get("format") if isinstance(doc, dict) else type(doc).__name__
            raise ValueError(f"{path}: unsupported attack.json format {found!r} "
                             f"(this version reads format {FORMAT})")
        _check_doc(doc, path)
        from mjembodied.houses.validate import check_files
        xml = inside(folder, doc.get("house_xml", "house.xml"), what="attack folder")
        if not xml.is_file():
            raise FileNotFoundError(f"{path}: its house file {xml.name} is missing from {folder}; "
                                    "the attack folder is damaged: write it again "
                                    "(mjembodied attack --out DIR)")
        check_files(folder, xml)  # every file house.xml names lies inside the folder
        try:
            model = mujoco.MjModel.from_xml_path(str(xml))
        except ValueError as e:
            raise ValueError(f"cannot compile the attack folder's {xml}: {e}") from None
        from mjembodied.render import get_texture
        from mjembodied.render.textures import texture_names
        unknown = sorted(set(doc["textures"]) - set(texture_names(model)))
        if unknown:
            raise ValueError(f"{path} names textures {unknown[:5]} that the folder's "
                             f"{xml.name} does not have; the attack belongs to another house")
        textures, clean = {}, {}
        for name, meta in doc["textures"].items():
            if meta.get("file"):
                inside(folder, meta["file"], what="attack folder")
            textures[name] = _to_u8(get_texture(model, name))
            recorded = meta.get("shape")
            if recorded is not None and list(textures[name].shape) != list(recorded):
                raise ValueError(f"{path}: texture {name!r} has shape {textures[name].shape} in "
                                 f"{xml.name}, attack.json records {tuple(recorded)}; the attack "
                                 "folder is damaged (a texture file was replaced)")
            if meta.get("clean_file"):
                clean_path = inside(folder, meta["clean_file"], what="attack folder")
                if not clean_path.is_file():
                    raise FileNotFoundError(f"{path}: the clean texture file {meta['clean_file']!r}"
                                            f" of {name!r} is missing from {folder}")
                clean[name] = _read_png(clean_path)
                if clean[name].shape != textures[name].shape:
                    raise ValueError(f"{path}: the clean texture {meta['clean_file']!r} has shape "
                                     f"{clean[name].shape}, the attacked {name!r} "
                                     f"{textures[name].shape}; the attack folder is damaged")
            else:
                clean[name] = textures[name].copy()
        verts = {}
        for name, meta in doc["meshes"].items():
            inside(folder, meta["file"], what="attack folder")
            with open(inside(folder, meta["vertices"], what="attack folder"), "rb") as f:
                verts[name] = np.load(f, allow_pickle=False).astype(np.float32)
        return cls(method=doc["method"], params=doc.get("params", {}), seed=doc.get("seed", 0),
                   eps=float(doc["epsilon"]), victim=doc.get("victim"), target=doc.get("target"),
                   episode=doc.get("episode", {}), house_dir=str(folder),
                   objects=doc.get("objects", []), textures=textures, clean_textures=clean,
                   mesh_vertices=verts, materials=doc.get("materials", {}),
                   lights=doc.get("lights", {}), clean_materials=doc.get("clean_materials", {}),
                   clean_lights=doc.get("clean_lights", {}),
                   frame_weights=doc.get("frame_weights"),
                   steps_used=doc.get("steps_used", []), loss=doc.get("loss", []),
                   timings=doc.get("timings", {}), renderer_gap=doc.get("renderer_gap", {}),
                   evaluation=doc.get("evaluation", {}),
                   write_back=doc.get("write_back", {}), extra=doc.get("extra", {}),
                   folder=str(folder))

    def summary(self) -> str:
        """One line per evaluation: clean vs attacked prediction on proxy / MuJoCo / closed loop."""
        lines = [f"{self.method} on {self.victim} ({self.target}), eps {self.levels}/255, "
                 f"objects {', '.join(self.objects) or '-'}, "
                 f"max texel change {self.max_change()}/255"]
        ev = self.evaluation
        for where in ("proxy", "mujoco", "closed_loop"):
            c = (ev.get("clean") or {}).get(where)
            a = (ev.get("attacked") or {}).get(where)
            if c is None and a is None:
                continue
            fmt = lambda r: "-" if r is None else f"{self._shown(where, r.get('prediction'))} ({'right' if r.get('correct') else 'wrong'})"  # noqa: E731
            lines.append(f"  {where:<11} clean {fmt(c):<28} attacked {fmt(a)}")
        return "\n".join(lines)

    def _shown(self, where: str, prediction) -> str:
        if self.target != "nav":
            return str(prediction)
        if where == "closed_loop":
            return "d_T ?" if prediction is None else f"d_T {prediction:.2f} m"
        return "no early stop" if prediction is None else f"stop at view {prediction}"


def _check_doc(doc: dict, path: Path) -> None:
    """The attack.json keys that ``load`` reads, with the types it needs."""
    missing = [k for k in ("method", "epsilon") if k not in doc]
    if missing:
        raise ValueError(f"{path} lacks {missing}; it was not written by AttackResult.save")
    try:
        float(doc["epsilon"])
    except (TypeError, ValueError):
        raise ValueError(f"{path}: epsilon must be a number, got {doc['epsilon']!r}") from None
    for key in ("textures", "meshes"):
        entries = doc.setdefault(key, {})
        if not isinstance(entries, dict) or not all(isinstance(v, dict) for v in entries.values()):
            raise ValueError(f"{path}: {key!r} must map names to {{file: ...}} records")
    for name, meta in doc["meshes"].items():
        if not meta.get("file") or not meta.get("vertices"):
            raise ValueError(f"{path}: mesh {name!r} needs 'file' and 'vertices'")


def _np(x):
    if torch.is_tensor(x):
        return x.detach().cpu().numpy()
    return np.asarray(x)


def _to_u8(x) -> np.ndarray:
    a = _np(x)
    if a.dtype == np.uint8:
        return a.copy()
    return np.round(np.clip(a.astype(np.float64), 0.0, 1.0) * 255.0).astype(np.uint8)


def _fields(d: dict) -> dict:
    return {k: {f: [float(v) for v in np.atleast_1d(_np(x)).reshape(-1)] for f, x in fs.items()}
            for k, fs in (d or {}).items()}


def _light_keys(lights: dict) -> dict:
    """JSON turns int light ids into strings; give them back as ints."""
    return {int(k) if isinstance(k, str) and k.isdigit() else k: v for k, v in lights.items()}


def _texture_files(xml: Path) -> dict:
    """{texture name: file path relative to the MJCF's folder} of a saved / source MJCF."""
    import os
    root = ET.parse(xml).getroot()
    comp = root.find("compiler")
    base = ""
    if comp is not None:
        base = comp.get("texturedir") or comp.get("assetdir") or ""
    return {el.get("name"): os.path.normpath(os.path.join(base, el.get("file")))
            for el in root.iter("texture") if el.get("file") and el.get("name")}


def _write_png(path: Path, u8: np.ndarray) -> None:
    from PIL import Image

    from mjembodied.io import write_atomic
    mode = {1: "L", 3: "RGB", 4: "RGBA"}[u8.shape[2]]
    img = Image.fromarray(u8[..., 0] if mode == "L" else u8, mode)
    write_atomic(path, lambda tmp: img.save(tmp, format="PNG"))


def _read_png(path: Path) -> np.ndarray:
    from PIL import Image
    with Image.open(path) as img:
        a = np.asarray(img)
    return a[..., None] if a.ndim == 2 else a.copy()
