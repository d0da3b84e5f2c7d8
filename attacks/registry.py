"""Attack registry: built-ins by name → ``"module:Class"``, plug-ins from entry points.

``available()`` lists the attacks that load; ``get(name, **params)`` builds one (unknown names
get the nearest-name suggestion); ``register(name, "module:Class" or class)`` adds one.
Third-party packages declare attacks under the entry-point group ``mjembodied.attacks``
(``name = "package.module:Class"``); the group is read on the first query, not on import,
and a plug-in that fails to load is named in a warning and skipped, never fatal.

Example::

    from mjembodied import attacks
    attacks.available()                       # ['gaussian', 'pgd', 'spatiotemporal', ...]
    attack = attacks.get("pgd", eps=8 / 255, steps=20, seed=0)
    result = attack(scene)                    # scene: attacks.AttackScene
"""

from __future__ import annotations

import importlib
import warnings

from mjembodied.errors import did_you_mean

ENTRY_POINT_GROUP = "mjembodied.attacks"

# Built-ins, imported only when asked for.
BUILTIN = {
    "pgd": "mjembodied.attacks.pgd:TexturePGD",
    "spatiotemporal": "mjembodied.attacks.spatiotemporal:SpatiotemporalAttack",
    "random-views": "mjembodied.attacks.spatiotemporal:RandomViewsAttack",
    "target-only": "mjembodied.attacks.spatiotemporal:TargetOnlyAttack",
    "meshadv": "mjembodied.attacks.meshadv:MeshAdvAttack",
    "zeng": "mjembodied.attacks.zeng:ZengAttack",
    "gaussian": "mjembodied.attacks.gaussian:GaussianAttack",
    "pgd2d": "mjembodied.attacks.pgd2d:PGD2DAttack",
    "shape": "mjembodied.attacks.shape:ShapeAttack",
}

_registry: dict = dict(BUILTIN)
_loaded: dict = {}
_broken: dict = {}
_entry_points_read = False


def register(name: str, target) -> None:
    """Make ``get(name)`` build ``target``: an :class:`~.base.Attack` subclass or its
    ``"module:Class"`` path (imported on first use). Re-registering a name replaces it."""
    from .base import Attack
    if not isinstance(name, str) or not name:
        raise ValueError(f"attack name must be a non-empty string, got {name!r}")
    if isinstance(target, str):
        if ":" not in target:
            raise ValueError(f"attack {name!r}: {target!r} must be 'module:Class'")
    elif not (isinstance(target, type) and issubclass(target, Attack)):
        raise ValueError(f"attack {name!r} must be an Attack subclass or 'module:Class', "
                         f"got {target!r}")
    _registry[name] = target
    _loaded.pop(name, None)
    _broken.pop(name, None)


def _read_entry_points() -> None:
    global _entry_points_read
    if _entry_points_read:
        return
    _entry_points_read = True
    from importlib.metadata import entry_points
    try:
        eps = entry_points(group=ENTRY_POINT_GROUP)
    except Exception as e:  # noqa: BLE001 - broken metadata must not break the registry
        warnings.warn(f"cannot read entry points {ENTRY_POINT_GROUP!r}: {e}", stacklevel=3)
        return
    for ep in eps:
        if ep.name in BUILTIN:
            warnings.warn(f"plug-in attack {ep.name!r} ({ep.value}) shadows a built-in name; "
                          "skipped", stacklevel=3)
            continue
        _registry.setdefault(ep.name, ep.value)


def _resolve(name: str):
    """The class of ``name``, importing it once; raises ``ImportError`` naming the plug-in."""
    from .base import Attack
    if name in _loaded:
        return _loaded[name]
    target = _registry[name]
    if isinstance(target, str):
        module, _, attr = target.partition(":")
        try:
            cls = getattr(importlib.import_module(module), attr)
        except Exception as e:  # noqa: BLE001 - any plug-in failure is reported, not raised raw
            raise ImportError(f"attack {name!r} ({target}) failed to load: "
                              f"{type(e).__name__}: {e}") from e
    else:
        cls = target
    if not (isinstance(cls, type) and issubclass(cls, Attack)):
        raise ImportError(f"attack {name!r} ({target}) is not an Attack subclass")
    _loaded[name] = cls
    return cls


def available() -> list[str]:
    """Sorted names of the attacks that load (broken plug-ins are warned about, once)."""
    _read_entry_points()
    names = []
    for name in sorted(_registry):
        try:
            _resolve(name)
            names.append(name)
        except ImportError as e:
            if name not in _broken:
                _broken[name] = str(e)
                warnings.warn(f"{e}; skipped", stacklevel=2)
    return names


def broken() -> dict:
    """{name: error} of the registered attacks that failed to load (after ``available()``)."""
    return dict(_broken)


def attack_class(name: str):
    """The :class:`~.base.Attack` subclass registered as ``name``."""
    _read_entry_points()
    if name not in _registry:
        hint = did_you_mean(name, sorted(_registry))
        raise ValueError(f"unknown attack {name!r}{'; ' + hint if hint else ''} "
                         f"(attacks: {', '.join(available())})")
    return _resolve(name)


def get(name: str, **params):
    """Build the attack ``name`` with ``params`` (eps, steps, seed and its own)."""
    return attack_class(name)(**params)


# -- check_attack ------------------------------------------------------------------------
class AttackCheckError(AssertionError):
    """A registered attack broke one of the properties :func:`check_attack` tests."""


_SCENES: dict = {}
FIXTURE_HOUSE = "tests/env/fixtures/tiny_house"


def check_scene(target: str = "qa", image_size: int = 48, meshes: bool = False):
    """A small real scene for checks: an oracle EQA (EVR for ``evr``) episode (seed 0, T-4)
    in the tiny fixture house of box geoms, or with ``meshes`` (or when the fixture is not
    there) in the first shipped house, whose objects are textured meshes; cached per
    arguments. The env stays open for the process (closed at exit)."""
    key = (target, int(image_size), bool(meshes))
    if key in _SCENES:
        return _SCENES[key]
    from pathlib import Path

    import mjembodied
    from mjembodied.episode import get as get_agent
    from mjembodied.episode import run_episode

    from .scene import AttackScene
    root = Path(__file__).resolve().parent.parent
    house = root / FIXTURE_HOUSE
    house = str(house) if (house / "house.xml").is_file() and not meshes else None
    task = "evr" if target == "evr" else "eqa"
    env = mjembodied.load(task, house=house, seed=0, spawn_steps=4, image_size=image_size,
                          max_steps=20)
    ep = run_episode(env, get_agent("oracle"), keep_frames=True, seed=0)
    victim = "pacman" if target == "nav" else None
    scene = AttackScene.from_episode(env, ep.record, victim=victim, target=target,
                                     frames=ep.frames)
    _SCENES[key] = scene
    return scene


def check_attack(cls, scene=None, steps: int = 2, **params) -> dict:
    """Check that attack class ``cls`` (or a registered name) keeps the attack contract on a
    real scene (default :func:`check_scene` for ``qa`` or its first target, in a house of
    meshes for shape attacks); runs it twice with ``steps`` iterations and ``params``; raises
    :class:`AttackCheckError` naming the broken property, returns a report dict:

    - budget: every reported texture within ``eps`` of its clean texels on the uint8 grid,
      and (texture-only attacks) the MuJoCo re-render of the recorded views changes no pixel
      by more than the budget (+1 for rounding: texel L∞ bounds it under modulate shading);
    - deterministic: two runs with the same seed give identical perturbations;
    - touches only what it reports: after ``result.apply`` on a model copy, every texture it
      does not report is bit-identical to the clean one;
    - gradients: the victim loss through the proxy reaches every perturbed texture (a
      finite gradient, non-zero for at least one texture in view).
    """
    import numpy as np
    import torch

    from .budget import TextureBudget
    from .evaluate import attacked_model
    if isinstance(cls, str):
        cls = attack_class(cls)
    target = "qa" if "qa" in cls.targets else next(iter(cls.targets))
    scene = scene if scene is not None else \
        check_scene(target, meshes="shape" in cls.perturbs)
    eps = params.pop("eps", 8 / 255)
    kw = dict(eps=eps, steps=steps, seed=params.pop("seed", 0), **params)
    report = {"attack": cls.name, "target": scene.target}
    a, b = cls(**kw)(scene, evaluate=False), cls(**kw)(scene, evaluate=False)

    def fail(what):
        raise AttackCheckError(f"attack {cls.name!r} ({cls.__module__}.{cls.__name__}): {what}")

    budget = TextureBudget(eps)
    for name, tex in a.textures.items():
        used = budget.levels_used(tex.astype(np.float64) / 255, a.clean_textures[name] / 255.0)
        if used > budget.levels:
            fail(f"texture {name!r} changes a texel by {used}/255, beyond eps "
                 f"{budget.levels}/255")
    report["max_texel_change"] = a.max_change()
    for name in set(a.textures) | set(b.textures):
        if name not in a.textures or name not in b.textures or \
                not np.array_equal(a.textures[name], b.textures[name]):
            fail(f"not deterministic under seed {kw['seed']}: texture {name!r} differs "
                 "between two runs (draw every random number from the generator passed "
                 "to forward)")
    for field in ("mesh_vertices", "materials", "lights"):
        if not _same(getattr(a, field), getattr(b, field)):
            fail(f"not deterministic under seed {kw['seed']}: {field} differ between runs")
    model = attacked_model(a, scene)
    from mjembodied.render.textures import texture_id, texture_names, texture_slice
    for name in texture_names(scene.model):
        if name in a.textures:
            continue
        sl, _ = texture_slice(model, texture_id(model, name))
        if not np.array_equal(model.tex_data[sl], scene._clean_data[sl]):
            fail(f"changes texture {name!r} without reporting it in the result")
    if a.textures and set(cls.perturbs) == {"texture"}:
        steps_used = list(scene.steps_used)
        att = scene.render_mujoco(steps_used, model=model).astype(np.int16)
        clean = np.round(scene.frames[steps_used].numpy() * 255).astype(np.int16)
        change = int(np.abs(att - clean).max())
        report["max_pixel_change"] = change
        if change > budget.levels + 1:
            fail(f"the MuJoCo re-render changes a pixel by {change}/255, beyond the budget "
                 f"{budget.levels}/255 (+1 rounding)")
    changed = a.changed_textures()
    if changed:
        leaves = {n: torch.from_numpy(a.textures[n].astype(np.float32) / 255.0)
                  .requires_grad_(True) for n in changed}
        frames = scene.render_proxy(leaves)
        scene.victim_loss(frames[None]).sum().backward()
        nonzero = []
        for n, leaf in leaves.items():
            if leaf.grad is None or not torch.isfinite(leaf.grad).all():
                fail(f"no finite gradient reaches texture {n!r} through the proxy")
            if leaf.grad.abs().sum() > 0:
                nonzero.append(n)
        in_view = {t for o in scene.visible_objects() for t in scene.object_textures(o)}
        if in_view & set(changed) and not nonzero:
            fail("the victim's gradient is zero on every perturbed texture in view")
        report["textures_with_gradient"] = nonzero
    report["textures"] = sorted(a.textures)
    report["changed"] = changed
    return report


def _same(x, y) -> bool:
    """Exact equality of nested dicts / lists / arrays."""
    import numpy as np
    if isinstance(x, dict) or isinstance(y, dict):
        return isinstance(x, dict) and isinstance(y, dict) and set(x) == set(y) and \
            all(_same(x[k], y[k]) for k in x)
    return np.array_equal(np.asarray(x), np.asarray(y))
