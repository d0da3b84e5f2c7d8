"""Registry of the live OpenGL contexts that show a model.

A runtime texture write must reach every context that has the model's textures on the GPU:
the project's :class:`~mjembodied.render.Renderer` instances register themselves, and
dm_control ``Physics`` objects are registered with :func:`track_physics` (the environments do
it; users holding their own ``Physics`` may call it too). Entries are weak references, so the
registry never keeps a renderer or a physics alive.
"""

from __future__ import annotations

import atexit
import concurrent.futures.thread  # noqa: F401  (its exit hook must be registered before ours)
import functools
import threading
import weakref
from typing import Callable, Iterator

_renderers: "weakref.WeakSet" = weakref.WeakSet()
_physics: "weakref.WeakSet" = weakref.WeakSet()


def register_renderer(renderer) -> None:
    _renderers.add(renderer)


def track_physics(physics) -> None:
    """Make texture writes to ``physics.model.ptr`` reach this dm_control Physics' context.

    A ``weakref.proxy`` (what composer's ``env.physics`` returns) cannot be weakly
    referenced; it is skipped — the environments register the Physics behind it themselves.
    """
    if isinstance(physics, (weakref.ProxyType, weakref.CallableProxyType)):
        return
    _physics.add(physics)


def live_contexts(model) -> Iterator[Callable]:
    """Yield, for every live context showing ``model``, ``call(fn, *args)``.

    ``call`` runs ``fn(*args, mjr_context)`` with that context current (dm_control runs its
    GL calls on a thread of its own, so this is the only safe way in). dm_control contexts
    that were never created (no render yet) are skipped: they read ``model.tex_data`` when
    they are created.
    """
    for renderer in list(_renderers):
        if renderer.model is model and renderer.is_open:
            yield renderer.call_in_context
    for physics in list(_physics):
        contexts = getattr(physics, "_contexts", None)
        if contexts is not None and physics.model.ptr is model:
            yield functools.partial(_call_in_physics, contexts)


def live_counts() -> dict:
    """How many GL contexts are open now: ``{"renderers": project Renderers not yet closed,
    "physics": tracked dm_control Physics holding a rendering context}`` (ints). Counts that
    grow over a long run are leaked contexts (``python -m benchmarks.long_run``)."""
    return {"renderers": sum(1 for r in list(_renderers) if r.is_open),
            "physics": sum(1 for p in list(_physics)
                           if getattr(p, "_contexts", None) is not None)}


def _call_in_physics(contexts, fn, *args):
    with contexts.gl.make_current() as ctx:
        return ctx.call(fn, *args, contexts.mujoco.ptr)


@atexit.register
def _close_renderers() -> None:
    # Contexts left to die at interpreter exit print EGL/OSMesa tracebacks; close them first
    # (atexit runs LIFO, so this runs before the GL backends' own exit hooks).
    for renderer in list(_renderers):
        renderer.close()


def _free_physics() -> None:
    # dm_control renders OSMesa contexts on a worker thread whose pool is shut down before
    # atexit hooks run; free tracked physics before that (threading exit hooks run LIFO).
    for physics in list(_physics):
        try:
            physics.free()
        except Exception:  # noqa: BLE001 - best effort at exit
            pass


threading._register_atexit(_free_physics)
