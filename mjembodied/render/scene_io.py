"""Save a model's current textures as a self-contained scene folder (MJCF + images).

``MjSpec.to_xml()`` cannot save buffer textures, so the source MJCF is rewritten instead:
every file it references is copied into the output folder (paths are resolved through the
compiler's ``assetdir`` / ``meshdir`` / ``texturedir`` and must stay inside the source
folder), and every named 2D texture is replaced by an image file holding the model's current
texels. PNG is lossless, so a PNG-saved scene renders pixel-identical images to the live
model. ``image_format="jpeg"`` is there to measure what compression costs an attack (the
paper saved JPGs): MuJoCo 4.0.1 loads only PNG/KTX texture files, so the texels are put
through a JPEG encode/decode at ``quality`` and the decoded pixels are stored as PNG.
"""

from __future__ import annotations

import io
import os
import shutil
import tempfile
import xml.etree.ElementTree as ET
from pathlib import Path

import mujoco
import numpy as np
from PIL import Image

from .textures import get_texture, texture_names

# Attributes that generate or reshape texels; they go once the texels come from a file.
_TEXEL_ATTRS = ("builtin", "rgb1", "rgb2", "mark", "markrgb", "random", "width", "height",
                "gridsize", "gridlayout", "content_type", "hflip", "vflip", "fileright",
                "fileleft", "fileup", "filedown", "filefront", "fileback")
_FILE_TAGS = {"mesh": "meshdir", "skin": "meshdir", "hfield": "texturedir",
              "texture": "texturedir"}
IMAGE_FORMATS = ("png", "jpeg", "jpg")
_UMASK = os.umask(0)
os.umask(_UMASK)
# Files that belong to a scene folder without being referenced by the MJCF.
SIDECARS = ("house.json",)


def inside(root: Path, rel: str) -> Path:
    """``root / rel`` resolved, refusing any path that leaves ``root``."""
    root = Path(root).resolve()
    target = (root / rel).resolve()
    if target != root and root not in target.parents:
        raise ValueError(f"path {rel!r} points outside the scene folder {root}; "
                         "scene files must live inside their own folder")
    return target


def write_atomic(path: Path, write) -> None:
    """Call ``write(tmp_path)`` then rename onto ``path``: no half-written file is ever seen."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=path.suffix)
    os.close(fd)
    try:
        write(tmp)
        os.chmod(tmp, 0o666 & ~_UMASK)  # mkstemp makes 0600; give the usual file mode
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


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
               quality: int = 95) -> Path:
    """Save ``model``'s current textures with the scene ``xml_path`` into ``out_dir``.

    Returns the path of the saved MJCF (same file name as ``xml_path``). Files are written
    atomically, the MJCF last, so an interrupted save never leaves a loadable scene that mixes
    old and new textures.
    """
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
    for el in root.iter():
        if el.tag not in _FILE_TAGS:
            continue
        name = el.get("name")
        if el.tag == "texture" and name in live and el.get("type", "2d") == "2d":
            for attr in _TEXEL_ATTRS:
                el.attrib.pop(attr, None)
            rel = f"textures/{name}.png"
            _save_image(get_texture(model, name), inside(out_dir, rel), image_format, quality)
            el.set("file", rel)
            continue
        file = el.get("file")
        if file:
            base = dirs[_FILE_TAGS[el.tag]] or dirs["assetdir"]
            rel = os.path.normpath(os.path.join(base, file))
            src = inside(src_root, rel)
            write_atomic(inside(out_dir, rel), lambda tmp, s=src: shutil.copyfile(s, tmp))
            el.set("file", Path(rel).as_posix())
    for name in SIDECARS:
        if (src_root / name).is_file():
            write_atomic(out_dir / name, lambda tmp, s=src_root / name: shutil.copyfile(s, tmp))
    out_xml = out_dir / xml_path.name
    write_atomic(out_xml, lambda tmp: tree.write(tmp, encoding="unicode"))
    return out_xml
