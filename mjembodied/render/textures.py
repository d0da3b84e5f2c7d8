"""Runtime 2D textures: read, validated write-back into ``model.tex_data``, live upload."""

from __future__ import annotations

import mujoco
import numpy as np

from mjembodied.errors import did_you_mean

from . import contexts


def _unwrap(model_or_physics):
    """Accept a ``mujoco.MjModel`` or a dm_control ``Physics`` (which is then tracked)."""
    ptr = getattr(getattr(model_or_physics, "model", None), "ptr", None)
    if isinstance(ptr, mujoco.MjModel):
        contexts.track_physics(model_or_physics)
        return ptr
    if not isinstance(model_or_physics, mujoco.MjModel):
        raise TypeError(f"expected mujoco.MjModel or dm_control Physics, "
                        f"got {type(model_or_physics).__name__}")
    return model_or_physics


def texture_names(model: mujoco.MjModel) -> list[str]:
    """Names of the model's 2D textures, in texture-id order."""
    return [model.texture(i).name for i in range(model.ntex)
            if model.tex_type[i] == mujoco.mjtTexture.mjTEXTURE_2D and model.texture(i).name]


def texture_id(model: mujoco.MjModel, name: str) -> int:
    """Id of the 2D texture ``name``; unknown names raise ``ValueError`` with suggestions."""
    tid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_TEXTURE, name) if isinstance(name, str) else -1
    if tid < 0:
        hint = did_you_mean(name, texture_names(model)) or \
            f"the model has {len(texture_names(model))} 2D textures (see texture_names(model))"
        raise ValueError(f"unknown texture {name!r}; {hint}")
    if model.tex_type[tid] != mujoco.mjtTexture.mjTEXTURE_2D:
        raise ValueError(f"texture {name!r} is not a 2D texture (cube and skybox textures "
                         "cannot be read or written here)")
    return tid


def texture_slice(model: mujoco.MjModel, tid: int) -> tuple[slice, tuple[int, int, int]]:
    """Where texture ``tid`` lives in ``model.tex_data``, and its (H, W, C) shape."""
    h, w, c = int(model.tex_height[tid]), int(model.tex_width[tid]), int(model.tex_nchannel[tid])
    adr = int(model.tex_adr[tid])
    return slice(adr, adr + h * w * c), (h, w, c)


def get_texture(model, name: str) -> np.ndarray:
    """The current texels of 2D texture ``name``: float32 (H, W, C) in [0, 1], row 0 = t 0."""
    model = _unwrap(model)
    sl, shape = texture_slice(model, texture_id(model, name))
    return model.tex_data[sl].reshape(shape).astype(np.float32) / 255.0


def set_texture(model, name: str, array) -> None:
    """Write ``array`` (H, W, C floats in [0, 1]) into texture ``name`` and upload it.

    The write is validated before anything changes (unknown name, wrong shape, non-finite
    values, values outside [0, 1] raise ``ValueError`` saying which), quantised to uint8 like
    an image file, stored in ``model.tex_data`` and uploaded to every live render context of
    the model, so the next render shows it.
    """
    model = _unwrap(model)
    tid = texture_id(model, name)
    sl, shape = texture_slice(model, tid)
    if hasattr(array, "detach"):  # torch tensor
        array = array.detach().cpu().numpy()
    arr = np.asarray(array, dtype=np.float64)
    if arr.shape != shape:
        raise ValueError(f"texture {name!r} has shape {shape} (H, W, C); got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"texture {name!r}: array has {int(np.sum(~np.isfinite(arr)))} "
                         "non-finite values (NaN or inf)")
    lo, hi = float(arr.min()), float(arr.max())
    if lo < 0.0 or hi > 1.0:
        raise ValueError(f"texture {name!r}: values must lie in [0, 1], got range "
                         f"[{lo:.4g}, {hi:.4g}]; clip the array first")
    model.tex_data[sl] = np.round(arr * 255.0).astype(np.uint8).reshape(-1)
    upload_texture(model, tid)


def upload_texture(model: mujoco.MjModel, tid: int) -> int:
    """Upload texture ``tid`` from ``model.tex_data`` to every live context; returns the count."""
    count = 0
    for call in contexts.live_contexts(model):
        call(lambda con: mujoco.mjr_uploadTexture(model, con, tid))
        count += 1
    return count
