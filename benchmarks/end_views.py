"""Does a navigator end looking at its target? The share of EQA episodes whose final frame
(and whose last 5 frames) show the target, by segmentation render, for the oracle and the
trained navigators on the same episodes — what QA after navigation can at best see.

  python -m benchmarks.end_views --split val --houses 12 --per-house 6     # the README figure
  python -m benchmarks.end_views --navigators pacman,nav-gru --spawns 10

Every navigator replays the same episodes (an environment with the same seed per house).
A frame "shows" the target when its geoms cover more than 0.2 % of the pixels.
"""

from __future__ import annotations

import argparse
import warnings

import mjembodied  # noqa: F401  (selects the GL backend: before mujoco is imported)
import mujoco
import numpy as np
import torch
from tqdm import tqdm

from mjembodied import agents
from mjembodied.agents.training import simdata
from mjembodied.episode import ModelAgent, OracleAgent, run_episode

SHOWN = 0.002


def _episode(env, navigator) -> dict:
    """One episode (the oracle when ``navigator`` is None): d_T and whether the final / any
    of the last 5 frames show the target (segmentation of every pose)."""
    agent = OracleAgent() if navigator is None else ModelAgent(navigator, answerer=None)
    res = run_episode(env, agent, keep_segmentation=True)
    model = env.physics.model.ptr
    gids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, g) for g in env.task.episode.targets[0].geoms]
    seen = [float(np.isin(seg, gids).mean()) for seg in res.segmentation]
    return {"d_T": res.record["d_T"], "final": seen[-1] > SHOWN, "last5": max(seen[-5:]) > SHOWN}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--split", default="val", choices=["val", "test"])
    ap.add_argument("--houses", type=int, default=12)
    ap.add_argument("--per-house", type=int, default=6, help="episodes per house, spawns cycled (default 6)")
    ap.add_argument("--spawns", default="10,30", help="spawn distances T₋N (default 10,30)")
    ap.add_argument("--navigators", default="pacman", help="comma list (the oracle always runs)")
    ap.add_argument("--seed", type=int, default=555)
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    spawns = [int(s) for s in args.spawns.split(",")]
    names = ["oracle"] + [n.strip() for n in args.navigators.split(",") if n.strip()]
    models = {n: agents.load(n) if n != "oracle" else None for n in names}
    qa = agents.load("qa")
    from mjembodied.env import load
    from mjembodied.env.questions import AnswerPrior
    prior = AnswerPrior.from_json(qa.metrics["balancing_prior"])
    rows = {(n, s): [] for n in names for s in spawns}
    folders = simdata.house_folders(simdata.split_seeds(args.split, args.houses))
    for i, folder in enumerate(tqdm(folders, desc="houses", unit="house")):
        for name in names:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                env = load("eqa", house=str(folder), seed=args.seed + i, answer_prior=prior, segmentation=True)
            try:
                for k in range(args.per_house):
                    env.task.spawn_steps = spawns[k % len(spawns)]
                    try:
                        rows[name, env.task.spawn_steps].append(_episode(env, models[name]))
                    except Exception as exc:  # no target this far away here
                        tqdm.write(f"{folder.name} {name}: skipped ({type(exc).__name__})")
            finally:
                env.close()
    print("| navigator | T₋N | n | final frame shows the target | any of the last 5 | "
          "d_T < 1 m: n | …final frame shows it |")
    print("|---|---|---|---|---|---|---|")
    for (name, spawn), r in rows.items():
        near = [x for x in r if x["d_T"] < 1]
        share = lambda xs, k: f"{100 * np.mean([x[k] for x in xs]):.0f} %" if xs else "—"  # noqa: E731
        print(f"| {name} | {spawn} | {len(r)} | {share(r, 'final')} | {share(r, 'last5')} | {len(near)} | "
              f"{share(near, 'final')} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
