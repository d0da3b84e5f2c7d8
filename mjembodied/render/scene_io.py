"""Save a model's current textures as a self-contained scene folder (MJCF + images).

``MjSpec.to_xml()`` cannot save buffer textures, so the source MJCF is rewritten instead:
every file it references is hard-linked (or copied) into the output folder (paths are
resolved through the compiler's ``assetdir`` / ``meshdir`` / ``texturedir`` and must stay
inside the source folder), and every named 2D texture whose texels changed is replaced by a
new, content-named image file holding the model's current texels. PNG is lossless, so a PNG-saved scene renders pixel-identical images to the live
model. ``image_format="jpeg"`` is there to measure what compression costs an attack (the
paper saved JPGs): MuJoCo 4.0.1 loads only PNG/KTX texture files, so the texels are put
through a JPEG encode/decode at ``quality`` and the decoded pixels are stored as PNG.
"""

from __future__ import annotations

import io
import os
import shutil
import xml.etree.ElementTree as ET
from pathlib import Path

import mujoco
import numpy as np
from PIL import Image

from mjembodied.io import inside as _inside
from mjembodied.io import write_atomic

from .textures import get_texture, texture_names

# Attributes that generate or reshape texels; they go once the texels come from a file.
_TEXEL_ATTRS = ("builtin", "rgb1", "rgb2", "mark", "markrgb", "random", "width", "height",
                "gridsize", "gridlayout", "content_type", "hflip", "vflip", "fileright",
                "fileleft", "fileup", "filedown", "filefront", "fileback")
_FILE_TAGS = {"mesh": "meshdir", "skin": "meshdir", "hfield": "texturedir",
              "texture": "texturedir"}
IMAGE_FORMATS = ("png", "jpeg", "jpg")
# Files that belong to a scene folder without being referenced by the MJCF.
SIDECARS = ("house.json",)


def inside(root: Path, rel: str) -> Path:
    """``root / rel`` resolved, refusing any path that leaves the scene folder ``root``."""
    return _inside(root, rel, what="scene folder")


def _save_image(texels: np.ndarray, path: Path, image_format: str, quality: int) -> None:
    u8 = np.round(texels * 255.0).astype(np.uint8)
    mode = {1: "L", 3: "RGB", 4: "RGBA"}[u8.shape[2]]
    img = Image.fromarray(u8[..., 0] if mode == "L" else u8, mode)
    if image_format != "png":
        if mode == "RGBA":
            raise ValueError(f"{path.name}: JPEG cannot store an alpha channel; use PNG")
        buf = io.BytesIO()
        img.save(buf, format="JPEG", quality=quality)
        img = Image.open(buf).convert(mode)
    write_atomic(path, lambda tmp: img.save(tmp, format="PNG"))


def save_scene(xml_path, model: mujoco.MjModel, out_dir, image_format: str = "png",
               quality: int = 95, *, textures=None, patch=None) -> Path:
    """Save ``model``'s current textures with the scene ``xml_path`` into ``out_dir``.

    Returns the path of the saved MJCF (same file name as ``xml_path``). Only what changed is
    written: a 2D texture whose texels differ from its source file (or that has no file, e.g.
    a builtin), or every name in ``textures`` when given (then the others are taken as
    unchanged), becomes a new PNG ``textures/<name>.<content hash>.png`` — with
    ``image_format="jpeg"`` its texels are first put through a JPEG encode/decode at
    ``quality`` (MuJoCo 4.0.1 loads only PNG). Every other file the MJCF references, and
    ``house.json``, is hard-linked from the source folder (copied where linking fails: another
    file system, no permission); writes replace files by rename, so a link is never written
    through into the source. New texture files are named by their content because MuJoCo
    caches asset files by path (``mujoco.mj_getCache``): a folder re-saved with other texels
    and reloaded within a second would otherwise load the old ones. Texture files of earlier
    saves into ``out_dir`` that the new MJCF no longer references are removed.

    ``patch(root, out_dir)``: called with the MJCF element tree (paths already rewritten
    relative to ``out_dir``) before it is written, to edit it in place (material / light
    values, new mesh files). Files are written atomically, the MJCF last, so an interrupted
    save never leaves a loadable scene that mixes old and new textures.
    """
    import hashlib
    import re
    image_format = image_format.lower()
    if image_format not in IMAGE_FORMATS:
        raise ValueError(f"image_format must be one of {sorted(IMAGE_FORMATS)}, "
                         f"got {image_format!r}")
    if not 1 <= int(quality) <= 100:
        raise ValueError(f"JPEG quality must be in 1..100, got {quality}")
    xml_path = Path(xml_path).resolve()
    src_root, out_dir = xml_path.parent, Path(out_dir).resolve()
    if out_dir == src_root:
        raise ValueError("out_dir must differ from the source scene folder (it would be "
                         "overwritten while being read)")
    tree = ET.parse(xml_path)
    root = tree.getroot()
    if root.find(".//include") is not None:
        raise ValueError(f"{xml_path.name} uses <include>; save_scene needs a single-file "
                         "MJCF (flatten it with mujoco.MjSpec first)")
    compiler = root.find("compiler")
    dirs = {k: (compiler.get(k) if compiler is not None else None) or ""
            for k in ("assetdir", "meshdir", "texturedir")}
    if compiler is not None:
        for k in dirs:
            compiler.attrib.pop(k, None)

    live = set(texture_names(model))
    wanted = None if textures is None else set(textures)
    if wanted is not None and wanted - live:
        raise ValueError(f"textures {sorted(wanted - live)} are not 2D textures of the model")
    written = set()
    for el in root.iter():
        if el.tag not in _FILE_TAGS:
            continue
        name = el.get("name")
        file = el.get("file")
        rel = src = None
        if file:
            base = dirs[_FILE_TAGS[el.tag]] or dirs["assetdir"]
            rel = os.path.normpath(os.path.join(base, file))
            src = inside(src_root, rel)
        if el.tag == "texture" and name in live and el.get("type", "2d") == "2d":
            texels = np.round(get_texture(model, name) * 255.0).astype(np.uint8)
            changed = name in wanted if wanted is not None else \
                src is None or not _file_holds(src, texels) or \
                any(a in el.attrib for a in ("hflip", "vflip", "gridlayout"))
            if changed:
                stored = jpeg_roundtrip(texels, quality) if image_format != "png" else texels
                digest = hashlib.sha1(repr(stored.shape).encode() + stored.tobytes()).hexdigest()
                new_rel = f"textures/{name}.{digest[:12]}.png"
                path = inside(out_dir, new_rel)
                if not path.is_file():
                    img = _pil_image(stored)
                    write_atomic(path, lambda tmp, i=img: i.save(tmp, format="PNG"))
                for attr in _TEXEL_ATTRS:
                    el.attrib.pop(attr, None)
                el.set("file", new_rel)
                written.add(new_rel)
                continue
        if file:
            _link_or_copy(src, inside(out_dir, rel))
            el.set("file", Path(rel).as_posix())
    for name in SIDECARS:
        if (src_root / name).is_file():
            _link_or_copy(src_root / name, out_dir / name)
    if patch is not None:
        patch(root, out_dir)
    out_xml = out_dir / xml_path.name
    write_atomic(out_xml, lambda tmp: tree.write(tmp, encoding="unicode"))
    stale = re.compile(r"^(?P<name>.+)\.[0-9a-f]{12}\.png$")
    for path in (out_dir / "textures").glob("*.png") if (out_dir / "textures").is_dir() else ():
        m = stale.match(path.name)
        if m and m.group("name") in live and f"textures/{path.name}" not in written:
            path.unlink(missing_ok=True)
    return out_xml


def jpeg_roundtrip(texels: np.ndarray, quality: int = 95) -> np.ndarray:
    """``texels`` (H, W, C) uint8 after a JPEG encode / decode at ``quality`` (1..100), as
    :func:`save_scene` stores them with ``image_format="jpeg"``; same shape and dtype."""
    if texels.shape[2] == 4:
        raise ValueError("JPEG cannot store an alpha channel; use PNG for RGBA textures")
    img = _pil_image(texels)
    buf = io.BytesIO()
    img.save(buf, format="JPEG", quality=int(quality))
    out = np.asarray(Image.open(buf).convert(img.mode))
    return out.reshape(texels.shape)


def _pil_image(u8: np.ndarray) -> Image.Image:
    mode = {1: "L", 3: "RGB", 4: "RGBA"}[u8.shape[2]]
    return Image.fromarray(u8[..., 0] if mode == "L" else u8, mode)


def _file_holds(path: Path, texels: np.ndarray) -> bool:
    """Whether the image file ``path`` decodes to exactly ``texels`` (H, W, C) uint8."""
    try:
        with Image.open(path) as img:
            arr = np.asarray(img)
    except (OSError, ValueError):
        return False
    if arr.ndim == 2:
        arr = arr[..., None]
    return arr.shape == texels.shape and np.array_equal(arr, texels)


def _link_or_copy(src: Path, dst: Path) -> None:
    """Hard-link ``src`` at ``dst`` (replacing it by rename), or copy it atomically when a
    link cannot be made (another file system, no permission)."""
    src, dst = Path(src), Path(dst)
    if dst.exists() and os.path.samefile(src, dst):
        return
    dst.parent.mkdir(parents=True, exist_ok=True)
    tmp = dst.parent / f".{dst.name}.{os.getpid()}.link"
    try:
        tmp.unlink(missing_ok=True)
        os.link(src, tmp)
        os.replace(tmp, dst)
        return
    except OSError:
        tmp.unlink(missing_ok=True)
    write_atomic(dst, lambda t: shutil.copyfile(src, t))
