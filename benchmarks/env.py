"""Environment steps per second with a 224x224 RGB observation, and where the time goes.

    python -m benchmarks.env [--house eval_10000] [--steps 300] [--size 224]

For discrete (EQA actions, cycling forward/left/forward/right with stop-free episodes) and
continuous actions, prints steps/s and the per-step split: physics (all mj_step substeps),
rendering (the egocentric observation: scene update + draw + read-back) and Python
overhead (everything else: composer, controller, observation plumbing). Wall-clock on the
current machine; run it on an otherwise idle machine for stable figures. ``cpu ms`` is the
process CPU time per step summed over all its threads (llvmpipe renders with several): on a
machine shared with other jobs wall-clock is inflated, while 1000 / cpu-ms stays a lower
bound of the steps/s an idle machine of the same cores reaches.
"""

from __future__ import annotations

import argparse
import time

import numpy as np


def measure(task: str, house: str, steps: int, size: int, mode: str, substeps: int,
            cull: bool = True):
    from mjembodied.env import load
    env = load(task, house=house, seed=0, spawn_steps=5, image_size=size, action_mode=mode,
               max_steps=10 ** 6, substeps=substeps, frustum_culling=cull)
    t_phys = [0.0]
    t_rend = [0.0]
    physics = env._physics  # the real object (env.physics is a weak proxy)
    raw_step = type(physics).step

    def timed_step(self, *a, **k):
        t = time.perf_counter()
        raw_step(self, *a, **k)
        t_phys[0] += time.perf_counter() - t

    raw_render = env.task.render

    def timed_render(p, m="rgb"):
        t = time.perf_counter()
        out = raw_render(p, m)
        t_rend[0] += time.perf_counter() - t
        return out

    type(physics).step = timed_step
    env.task.render = timed_render
    try:
        env.reset()
        rng = np.random.default_rng(0)
        cycle = [0, 1, 0, 2]
        answer = {"answer": 0} if env.task.answers else {}
        for i in range(20):  # warm-up
            env.step(_action(mode, cycle[i % 4], rng, answer))
        t_phys[0] = t_rend[0] = 0.0
        t0, c0 = time.perf_counter(), time.process_time()
        for i in range(steps):
            env.step(_action(mode, cycle[i % 4], rng, answer))
        total, cpu = time.perf_counter() - t0, time.process_time() - c0
    finally:
        type(physics).step = raw_step
        env.close()
    per = 1000.0 / steps
    return {"task": task, "mode": mode, "steps_per_s": steps / total, "ms_step": total * per,
            "physics_ms": t_phys[0] * per, "render_ms": t_rend[0] * per,
            "python_ms": (total - t_phys[0] - t_rend[0]) * per, "substeps": substeps,
            "cpu_ms": cpu * per}


def _action(mode, move, rng, answer):
    if mode == "discrete":
        return {"move": move, **answer}
    return {"move": np.array([0.6, float(rng.uniform(-1, 1))]), "stop": 0, **answer}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--house", default="eval_10000")
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--size", type=int, default=224)
    ap.add_argument("--substeps", type=int, default=12)
    ap.add_argument("--tasks", default="eqa,objectnav")
    ap.add_argument("--no-cull", action="store_true", help="render without frustum culling")
    a = ap.parse_args()
    import mjembodied  # noqa: F401  (headless backend)
    from mjembodied.render import backend
    print(f"house {a.house}, {a.size}x{a.size} RGB, {a.steps} steps, {a.substeps} substeps/action, "
          f"GL backend {backend.current()}, frustum culling {'off' if a.no_cull else 'on'}")
    import os
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    print(f"{'task':<10}{'actions':<12}{'steps/s':>9}{'ms/step':>9}{'physics':>9}{'render':>9}"
          f"{'python':>9}{'cpu ms':>9}{'1000/cpu':>9}")
    for task in a.tasks.split(","):
        for mode in ("discrete", "continuous"):
            r = measure(task, a.house, a.steps, a.size, mode, a.substeps, not a.no_cull)
            print(f"{r['task']:<10}{r['mode']:<12}{r['steps_per_s']:>9.1f}{r['ms_step']:>9.2f}"
                  f"{r['physics_ms']:>9.2f}{r['render_ms']:>9.2f}{r['python_ms']:>9.2f}"
                  f"{r['cpu_ms']:>9.2f}{1000 / r['cpu_ms']:>9.1f}")


if __name__ == "__main__":
    main()
