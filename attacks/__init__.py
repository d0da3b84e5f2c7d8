"""Attack plug-ins: texture (and shape / material / light) attacks on embodied agents through
the differentiable proxy renderer, written back into MuJoCo.

- :class:`AttackScene` — what an attack sees of one recorded episode;
- :class:`Attack` — the base class (a subclass writes only ``forward``), :class:`Perturbation`,
  :class:`TextureBudget`;
- :class:`AttackResult` — ``.apply(model_or_physics)``, ``.save(dir)``, ``.load(dir)``;
- the registry: :func:`available`, :func:`get`, :func:`register`, :func:`check_attack`;
- evaluation: :mod:`.evaluate` (proxy / MuJoCo / closed loop), :func:`sweep`.

Installed as ``mjembodied.attacks``. Example::

    import mjembodied
    from mjembodied import attacks
    from mjembodied.episode import get as get_agent, run_episode

    env = mjembodied.load("eqa", house="eval_10000", seed=0, spawn_steps=10)
    ep = run_episode(env, get_agent("oracle"), keep_frames=True)
    scene = attacks.AttackScene.from_episode(env, ep.record, frames=ep.frames)
    result = attacks.get("pgd", eps=16 / 255, steps=30)(scene)
    result.save("out/attack")          # a loadable house folder + attack.json
"""

from .base import Attack, Perturbation
from .budget import TextureBudget
from .registry import attack_class, available, check_attack, get, register
from .result import AttackResult
from .scene import AttackScene

__all__ = ["Attack", "Perturbation", "TextureBudget", "AttackScene", "AttackResult",
           "available", "get", "register", "attack_class", "check_attack", "sweep"]


def __getattr__(name):
    if name == "sweep":
        from .sweep import sweep
        return sweep
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
