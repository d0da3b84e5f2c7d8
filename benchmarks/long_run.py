"""Long runs in one process: flat memory and no leaked GL contexts.

    python -m benchmarks.long_run [--part env|attacks|all] [--steps 10000] [--episodes 200]
        [--switch-every 4] [--attacks 200] [--attack-steps 2] [--closed-loop-every 20]
        [--image-size 64] [--sample-every 10] [--out FILE.json]

``env``: ``--steps`` environment steps with an RGB observation rendered at every step, in
``--episodes`` episodes (each a ``reset``; random non-stop actions, so each episode runs
``steps / episodes`` steps to its step limit); every ``--switch-every``-th episode closes
the environment and loads the next house (the shipped houses in turn, tasks eqa / evr /
objectnav in turn, every other environment with a ``texture_noise`` perturbation redrawn
and uploaded at every reset).

``attacks``: ``--attacks`` consecutive ``pgd`` attacks (``--attack-steps`` iterations,
eps 8/255, 48x48 views) over recorded episodes in the tiny fixture house (box geoms) and
the first shipped house (meshes), each evaluated open loop (proxy + a MuJoCo render of a
private model copy), saved as an attack folder and loaded back; every
``--closed-loop-every``-th also re-runs the agent closed loop in the perturbed house.

Every ``--sample-every`` episodes / attacks a row is printed: resident memory (VmRSS),
open GL contexts from the registry (:func:`mjembodied.render.contexts.live_counts`:
project Renderers, dm_control Physics contexts), live ``mujoco.Renderer`` objects and
dm_control GL contexts found by the garbage collector (a cross-check independent of the
registry), threads and open file descriptors. The summary gives RSS at start (after the
imports), after the warm-up (the first ``--warmup`` fraction of the run: first visits of
every house fill MuJoCo's asset cache and the planner's JIT), at the end, the growth over
the measured part and its least-squares slope, and the contexts left when everything is
closed. ``--out`` writes all of it as JSON. Exit code 1 when memory grows by more than
``--max-growth-mb`` after the warm-up or a context is left open.

Under CPU contention the wall times are not comparable between runs; memory and context
counts are.
"""

from __future__ import annotations

import argparse
import gc
import os
import sys
import tempfile
import threading
import time
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
FIXTURE_HOUSE = ROOT / "tests" / "env" / "fixtures" / "tiny_house"
TASKS = ("eqa", "evr", "objectnav")


def rss_mb() -> float:
    """Resident set size of this process, MiB (``VmRSS`` of /proc/self/status)."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024.0
    raise RuntimeError("no VmRSS in /proc/self/status (Linux only)")


def open_fds() -> int:
    return len(os.listdir("/proc/self/fd"))


def gc_contexts() -> dict:
    """GL contexts still alive according to the garbage collector: ``mujoco.Renderer``
    objects with an MjrContext, dm_control GL contexts not yet freed."""
    import mujoco
    from dm_control._render import base as dm_base
    gc.collect()
    mj = dm = 0
    with warnings.catch_warnings():  # isinstance on deprecated torch objects warns
        warnings.simplefilter("ignore")
        objects = gc.get_objects()
        found = [o for o in objects if isinstance(o, (mujoco.Renderer, dm_base.ContextBase))]
    del objects
    for o in found:
        if isinstance(o, mujoco.Renderer):
            mj += getattr(o, "_mjr_context", None) is not None
        elif isinstance(o, dm_base.ContextBase):
            dm += not o.terminated
    return {"mujoco_renderers": mj, "dm_contexts": dm}


def sample(index: int, steps: int, t0: float) -> dict:
    from mjembodied.render.contexts import live_counts
    gcc = gc_contexts()
    live = live_counts()
    return {"i": index, "steps": steps, "s": round(time.perf_counter() - t0, 1),
            "rss_mb": round(rss_mb(), 1), "renderers": live["renderers"],
            "physics": live["physics"], "gc_mj": gcc["mujoco_renderers"],
            "gc_dm": gcc["dm_contexts"], "threads": threading.active_count(), "fds": open_fds()}


COLUMNS = ("i", "steps", "s", "rss_mb", "renderers", "physics", "gc_mj", "gc_dm", "threads",
           "fds")


def print_row(row: dict, header: bool = False) -> None:
    if header:
        print("  ".join(f"{c:>9}" for c in COLUMNS), flush=True)
    print("  ".join(f"{row[c]:>9}" for c in COLUMNS), flush=True)


def run_env(steps: int, episodes: int, switch_every: int, image_size: int,
            sample_every: int) -> list[dict]:
    """The environment part; returns the sample rows (row 0: before the first house)."""
    import mjembodied
    from mjembodied.houses import shipped
    houses = shipped()
    if not houses:
        raise SystemExit("no shipped houses in scenes_mjcf/")
    per_episode = max(1, steps // episodes)
    rng = np.random.default_rng(0)
    t0 = time.perf_counter()
    rows = [sample(0, 0, t0)]
    print_row(rows[0], header=True)
    env, n_env, done = None, 0, 0
    try:
        for ep in range(episodes):
            if env is None or ep % switch_every == 0:
                if env is not None:
                    env.close()
                house, task = houses[n_env % len(houses)], TASKS[n_env % len(TASKS)]
                pert = {"family": "texture_noise", "severity": 0.1, "redraw": True} \
                    if n_env % 2 else None
                env = mjembodied.load(task, house=house, seed=n_env, spawn_steps=5,
                                      image_size=image_size, max_steps=per_episode,
                                      perturbation=pert)
                n_env += 1
            ts = env.reset()
            answer = {"answer": 0} if env.task.answers else {}
            n = per_episode if ep < episodes - 1 else steps - done
            env.task.max_steps = max(n, 1)
            for _ in range(n):
                ts = env.step({"move": int(rng.integers(0, 3)), **answer})
                assert ts.observation["rgb"].shape[:2] == (image_size, image_size)
                done += 1
            if (ep + 1) % sample_every == 0 or ep == episodes - 1:
                rows.append(sample(ep + 1, done, t0))
                print_row(rows[-1])
    finally:
        if env is not None:
            env.close()
    return rows


def _scenes(image_size: int):
    import mjembodied
    from mjembodied import attacks
    from mjembodied.episode import get, run_episode
    out = []
    for house in (str(FIXTURE_HOUSE), None):
        env = mjembodied.load("eqa", house=house, seed=0, spawn_steps=4,
                              image_size=image_size, max_steps=20)
        ep = run_episode(env, get("oracle"), keep_frames=True, seed=0)
        out.append((env, attacks.AttackScene.from_episode(env, ep.record, frames=ep.frames)))
    return out


def run_attacks(n: int, attack_steps: int, closed_every: int, image_size: int,
                sample_every: int) -> list[dict]:
    """The attack part; returns the sample rows (row 0: before the scenes are built)."""
    from mjembodied import attacks
    from mjembodied.episode import get
    t0 = time.perf_counter()
    rows = [sample(0, 0, t0)]
    print_row(rows[0], header=True)
    scenes = _scenes(image_size)
    try:
        with tempfile.TemporaryDirectory(prefix="mjembodied-long-run-") as tmp:
            for i in range(n):
                env, scene = scenes[i % len(scenes)]
                result = attacks.get("pgd", eps=8 / 255, steps=attack_steps, seed=i)(scene)
                folder = result.save(Path(tmp) / f"a{i % 4}")
                back = attacks.AttackResult.load(folder)
                if back.changed_textures() != result.changed_textures():
                    raise AssertionError(f"attack {i}: the saved folder lost textures")
                if closed_every and (i + 1) % closed_every == 0:
                    attacks.evaluate.closed_loop(result, get("oracle"),
                                                 clean_record=scene.record)
                if (i + 1) % sample_every == 0 or i == n - 1:
                    rows.append(sample(i + 1, i + 1, t0))
                    print_row(rows[-1])
    finally:
        for env, _ in scenes:
            env.close()
        del scenes
    return rows


def summarise(name: str, rows: list[dict], warmup: float, max_growth: float) -> dict:
    """Start / warm / end RSS, growth and slope after the warm-up, contexts at the end."""
    start = rows[0]
    body = rows[1:]
    k = min(len(body) - 1, max(0, int(round(warmup * len(body)))))
    warm, end = body[k], body[-1]
    xs = np.array([r["i"] for r in body[k:]], float)
    ys = np.array([r["rss_mb"] for r in body[k:]], float)
    slope = float(np.polyfit(xs, ys, 1)[0]) * 100 if len(xs) > 1 else 0.0
    most = {c: max(r[c] for r in body) for c in ("renderers", "physics", "gc_mj", "gc_dm")}
    return {"part": name, "rss_start_mb": start["rss_mb"], "rss_warm_mb": warm["rss_mb"],
            "warm_at": warm["i"], "rss_end_mb": end["rss_mb"],
            "rss_peak_mb": max(r["rss_mb"] for r in body),
            "growth_after_warmup_mb": round(end["rss_mb"] - warm["rss_mb"], 1),
            "slope_mb_per_100": round(slope, 2), "max_open": most,
            "threads_start": start["threads"], "threads_end": end["threads"],
            "fds_start": start["fds"], "fds_end": end["fds"],
            "flat": end["rss_mb"] - warm["rss_mb"] <= max_growth,
            "seconds": end["s"], "rows": rows}


def closed_contexts() -> dict:
    """Contexts left after every environment / scene of the run is closed and collected."""
    from mjembodied.render.contexts import live_counts
    gc.collect()
    return {**live_counts(), **gc_contexts()}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--part", choices=["env", "attacks", "all"], default="all")
    p.add_argument("--steps", type=int, default=10000)
    p.add_argument("--episodes", type=int, default=200)
    p.add_argument("--switch-every", type=int, default=4,
                   help="episodes per environment before switching house (default 4)")
    p.add_argument("--attacks", type=int, default=200)
    p.add_argument("--attack-steps", type=int, default=2)
    p.add_argument("--closed-loop-every", type=int, default=20)
    p.add_argument("--image-size", type=int, default=64)
    p.add_argument("--sample-every", type=int, default=10)
    p.add_argument("--warmup", type=float, default=0.25,
                   help="fraction of the samples counted as warm-up (default 0.25)")
    p.add_argument("--max-growth-mb", type=float, default=40.0)
    p.add_argument("--out", default=None, help="write the rows and summary as JSON")
    args = p.parse_args(argv)
    for name in ("steps", "episodes", "switch_every", "attacks", "attack_steps", "sample_every"):
        if getattr(args, name) < 1:
            p.error(f"--{name.replace('_', '-')} must be >= 1")
    if args.out:
        from mjembodied.io import check_output_file
        check_output_file(args.out)
    import torch
    torch.set_num_threads(1)
    import mjembodied  # noqa: F401  (GL backend first)
    from mjembodied.env import registry  # noqa: F401  (dm_control imported before "start")

    report = {"argv": sys.argv[1:], "parts": []}
    if args.part in ("env", "all"):
        print(f"== env: {args.steps} steps, {args.episodes} episodes, new house every "
              f"{args.switch_every}, {args.image_size}px", flush=True)
        rows = run_env(args.steps, args.episodes, args.switch_every, args.image_size,
                       args.sample_every)
        report["parts"].append(summarise("env", rows, args.warmup, args.max_growth_mb))
    if args.part in ("attacks", "all"):
        print(f"== attacks: {args.attacks} x pgd ({args.attack_steps} steps, 48px), closed "
              f"loop every {args.closed_loop_every}", flush=True)
        rows = run_attacks(args.attacks, args.attack_steps, args.closed_loop_every, 48,
                           args.sample_every)
        report["parts"].append(summarise("attacks", rows, args.warmup, args.max_growth_mb))
    report["contexts_after_close"] = closed_contexts()
    ok = True
    print()
    print(f"{'part':<8} {'RSS start':>9} {'warm':>9} {'end':>9} {'peak':>9} {'growth':>8} "
          f"{'MB/100':>7} {'max open (reg/phys/gc)':>24} {'threads':>9} {'fds':>9}")
    for s in report["parts"]:
        m = s["max_open"]
        print(f"{s['part']:<8} {s['rss_start_mb']:>9.1f} {s['rss_warm_mb']:>9.1f} "
              f"{s['rss_end_mb']:>9.1f} {s['rss_peak_mb']:>9.1f} "
              f"{s['growth_after_warmup_mb']:>8.1f} {s['slope_mb_per_100']:>7.2f} "
              f"{m['renderers']:>8}/{m['physics']}/{m['gc_mj']}+{m['gc_dm']:<7} "
              f"{s['threads_start']:>4}->{s['threads_end']:<4} "
              f"{s['fds_start']:>4}->{s['fds_end']:<4}")
        ok &= s["flat"]
    left = report["contexts_after_close"]
    print(f"contexts after closing everything: {left}")
    ok &= not any(left.values())
    report["ok"] = bool(ok)
    if args.out:
        from mjembodied.io import write_json
        write_json(args.out, report)
        print(f"wrote {args.out}")
    print("OK: flat memory, no context left open" if ok else
          "FAIL: memory grew or a context was left open (see the table)")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
