"""Train an agent model on simulator data (training-seed houses only).

  mjembodied train nav --model pacman|nav-gru|nav-react|vis-vgg --out DIR
  mjembodied train qa  --model qa|qa-question-only --out DIR
  mjembodied train qa  --noise-sigma 0.38 | --adversarial [--adv-eps 32 --adv-steps 2] --out DIR
  mjembodied train evr --model evr --out DIR
  mjembodied train nav --model pacman --executor ray [--ray-address HEAD:6379] --out DIR

Stages, each cached under --data (default DIR/data) and re-used by later runs: a visual
encoder pre-trained once on class-weighted segmentation + depth + reconstruction + palette
colour of egocentric views in training houses, then frozen → oracle episodes (and, for
qa/evr, target views) on training and validation houses (disjoint seeds), one shard per house
made by --workers processes (or Ray tasks, --executor ray) → per-encoder features of their
frames → behaviour cloning with optional DAgger rounds and closed-loop RL fine-tuning (navigators; --init fine-tunes a
finished checkpoint) or supervised training (QA / EVR), keeping the epoch best on the
validation houses. Writes DIR/<model>.pt (a checkpoint
`mjembodied.agents.load(name, path=...)` reads) and DIR/train.json (arguments, per-epoch
history, validation figures). A killed run resumes: finished houses are kept, training
continues from DIR/<model>.resume.pt. Deterministic under --seed, whatever --workers and
--executor are. --executor ray runs the data workers (simulator episodes, feature encoding) as
Ray tasks on a local Ray instance, or on the cluster at --ray-address: there every node must
see the --data folder at the same path (a shared filesystem), as the workers write their shard
files into it directly. Training itself runs in this process.

Robust QA (`train qa --noise-sigma S` → DIR/qa-gt.pt, `--adversarial` → DIR/qa-at.pt):
fine-tunes the QA checkpoint --init (default the shipped one) on frames of the same oracle
episodes and target views, each batch holding every clean example and a perturbed copy
(Gaussian pixel noise, or L-inf PGD on the frames), see mjembodied.agents.training.robust.
"""

from __future__ import annotations

import os

from ._args import add_executor_arguments, check_executor

NAME = "train"
HELP = "train a navigator (PACMAN, NAV-GRU, NAV-React, VIS-VGG), the QA or the EVR model"

TASK_MODELS = {"nav": ("pacman", "nav-gru", "nav-react", "vis-vgg"),
               "qa": ("qa", "qa-question-only"), "evr": ("evr",)}


def add_arguments(parser) -> None:
    parser.add_argument("task", choices=sorted(TASK_MODELS), help="what to train")
    parser.add_argument("--model", help="model name (see above; required but for `train qa --noise-sigma` / "
                                        "`--adversarial`, which fine-tune qa)")
    parser.add_argument("--out", required=True, help="output folder")
    parser.add_argument("--data", help="data cache folder shared between runs (default OUT/data)")
    parser.add_argument("--train-houses", type=int, default=120, help="training houses (default 120)")
    parser.add_argument("--val-houses", type=int, default=12, help="validation houses (default 12)")
    parser.add_argument("--view-houses", type=int, default=360,
                        help="qa/evr: training houses for extra target-view examples (default 360)")
    parser.add_argument("--plain-encoder", action="store_true",
                        help="use an encoder pre-trained without the palette-colour head (by default "
                             "every model's encoder also learns each object's palette colour per pixel)")
    parser.add_argument("--epochs", type=int, help="training epochs (default: per model; robust QA: passes "
                                                     "over the data, default 1, validated 4 times a pass)")
    parser.add_argument("--pretrain-epochs", type=int, default=20, help="encoder pre-training epochs (default 20)")
    parser.add_argument("--pretrain-houses", type=int, default=120,
                        help="training houses the encoder's pre-training views come from (default 120)")
    parser.add_argument("--pretrain-views", type=int, default=30, help="pre-training views per house (default 30)")
    parser.add_argument("--dagger-rounds", type=int, default=0,
                        help="navigators: DAgger rounds after behaviour cloning (default 0)")
    parser.add_argument("--dagger-houses", type=int, default=20, help="training houses per DAgger round")
    parser.add_argument("--look-aux", type=float, default=0.0,
                        help="navigators: weight of an auxiliary loss teaching the look where the target "
                             "is in each frame, from segmentation renders of the episodes (default 0: off)")
    parser.add_argument("--crop-starts", type=int, default=0, metavar="K",
                        help="navigators: K extra copies of each cloning episode cut to start at a random "
                             "later frame, a nearer spawn, so the planner learns to stop at the target rather "
                             "than after the T-10/30/50 episode lengths (default 0: off)")
    parser.add_argument("--rl-iterations", type=int, default=0,
                        help="navigators: rounds of closed-loop RL fine-tuning after cloning (PACMAN-RL+Q: "
                             "return -d_T + 1 for a right QA answer; about 1 min a round on 2 cores; default 0)")
    parser.add_argument("--init", metavar="CKPT",
                        help="navigators: fine-tune this checkpoint with --rl-iterations instead of "
                             "cloning from scratch (e.g. agents/checkpoints/pacman.pt); qa with "
                             "--noise-sigma / --adversarial: the QA checkpoint to fine-tune "
                             "(default the shipped agents/checkpoints/qa.pt)")
    robust = parser.add_argument_group("robust QA (train qa): Gaussian-noise (GT) or adversarial (AT) fine-tuning")
    robust.add_argument("--noise-sigma", type=float, metavar="S",
                        help="GT: fine-tune on frames with Gaussian pixel noise of std S (the paper's 0.38), "
                             "clipped to [0, 1]; writes OUT/qa-gt.pt")
    robust.add_argument("--adversarial", action="store_true",
                        help="AT: fine-tune on frames attacked by L-inf PGD against the model being "
                             "trained; writes OUT/qa-at.pt")
    robust.add_argument("--adv-eps", type=float, default=32.0, help="AT: L-inf radius in /255 units (default 32)")
    robust.add_argument("--adv-steps", type=int, default=2, help="AT: PGD steps per batch (default 2)")
    robust.add_argument("--adv-eps-start", type=float, metavar="E",
                        help="AT: an epsilon curriculum, the training radius ramping linearly from E "
                             "(/255) to --adv-eps over the first pass (default: --adv-eps throughout; "
                             "validation always attacks at --adv-eps)")
    robust.add_argument("--heads-only", action="store_true",
                        help="GT/AT: keep the visual encoder frozen (default: fine-tune it too)")
    parser.add_argument("--seed", type=int, default=0, help="seed for every random choice")
    parser.add_argument("--init-seed", type=int, default=None,
                        help="seed of the model's initial weights and batch order only (default: --seed); "
                             "another initialisation of the same recipe on the same simulator data")
    parser.add_argument("--threads", type=int, default=1, help="torch CPU threads (default 1)")
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1,
                        help="processes generating simulator data, one house each (default: all cores; "
                             "with --executor ray and no --ray-address: the local Ray instance's CPUs); "
                             "the data does not depend on it")
    add_executor_arguments(parser, "the data workers", "the data is the same either way",
                           " and must see the --data folder at the same path, a shared filesystem: "
                           "the workers write their shard files there directly")


def outputs(args) -> dict:
    return {"out": "dir", "data": "dir"}


def check_model(task: str, model: str | None) -> None:
    """``ValueError`` naming the models ``train TASK`` trains (and the closest) unless
    ``model`` is one of them."""
    if model is None:
        raise ValueError(f"--model is required for `mjembodied train {task}` "
                         f"(one of {', '.join(TASK_MODELS[task])})")
    if model in TASK_MODELS[task]:
        return
    from ..errors import did_you_mean
    other = [t for t, models in TASK_MODELS.items() if model in models]
    if other:
        raise ValueError(f"--model {model} is trained by `mjembodied train {other[0]}`, not "
                         f"`train {task}`; `train {task}` trains {', '.join(TASK_MODELS[task])}")
    hint = did_you_mean(model, TASK_MODELS[task])
    raise ValueError(f"unknown --model {model!r} for `mjembodied train {task}`"
                     + (f"; {hint}" if hint else "")
                     + f" (`train {task}` trains {', '.join(TASK_MODELS[task])})")


def robust_recipe(args) -> dict | None:
    """The :class:`~mjembodied.agents.training.robust.RobustRecipe` fields that
    ``--noise-sigma`` / ``--adversarial`` ask for, or None; ``ValueError`` for a combination
    that cannot work (checked before anything heavy is imported)."""
    noise, adversarial = getattr(args, "noise_sigma", None), getattr(args, "adversarial", False)
    if noise is None and not adversarial:
        return None
    if args.task != "qa":
        raise ValueError(f"--noise-sigma / --adversarial fine-tune the QA model: use `mjembodied train qa`, "
                         f"not `train {args.task}`")
    if noise is not None and adversarial:
        raise ValueError("choose one of --noise-sigma (GT) and --adversarial (AT)")
    if args.model not in (None, "qa"):
        raise ValueError(f"--noise-sigma / --adversarial fine-tune qa, not {args.model!r}; drop --model")
    if not 0 < args.adv_eps <= 255:
        raise ValueError(f"--adv-eps is in /255 units, in (0, 255] (32 = 32/255), got {args.adv_eps}")
    if noise is not None and not noise > 0:
        raise ValueError(f"--noise-sigma must be > 0 (the paper's GT uses 0.38), got {noise}")
    if adversarial and args.adv_steps < 1:
        raise ValueError(f"--adv-steps must be >= 1, got {args.adv_steps}")
    start = getattr(args, "adv_eps_start", None)
    if start is not None and not (adversarial and 0 < start <= args.adv_eps):
        raise ValueError(f"--adv-eps-start is the AT curriculum's first radius, in (0, --adv-eps = "
                         f"{args.adv_eps:g}] /255, with --adversarial; got {start:g}")
    if noise is not None:
        return {"mode": "noise", "sigma": noise, "heads_only": args.heads_only}
    return {"mode": "adversarial", "eps": args.adv_eps / 255, "steps": args.adv_steps,
            "eps_start": None if start is None else start / 255, "heads_only": args.heads_only}


def run(args) -> int:
    check_executor(args)
    recipe = robust_recipe(args)
    if recipe is not None:
        args.model = "qa"
    check_model(args.task, args.model)  # before anything heavy is imported
    if args.init and not os.path.isfile(args.init):
        raise FileNotFoundError(f"--init {args.init}: no such checkpoint file")

    import torch

    from ..agents.training.pipeline import Pipeline
    from ..io import write_json
    from ..render import backend

    backend.require()  # the data workers render: fail here, once, if no GL backend works
    ray_executor = None
    if args.executor == "ray":  # fail fast (no Ray, nothing at --ray-address); one Ray for all stages
        from ..bench.executor import make_executor
        ray_executor = make_executor("ray", max(1, args.workers), 1, address=args.ray_address)
    try:
        torch.set_num_threads(max(1, args.threads))
        pipe = Pipeline(args.data or f"{args.out}/data", train_houses=args.train_houses,
                        val_houses=args.val_houses, seed=args.seed,
                        pretrain_epochs=args.pretrain_epochs, pretrain_views=args.pretrain_views,
                        pretrain_houses=args.pretrain_houses,
                        view_houses=args.view_houses, color=not args.plain_encoder, workers=args.workers,
                        executor=args.executor, ray_address=args.ray_address)
        if recipe is not None:
            from ..agents.registry import checkpoint_path
            from ..agents.training.robust import RobustRecipe, train_robust
            result = train_robust(pipe, args.init or checkpoint_path("qa"), args.out, RobustRecipe(**recipe),
                                  passes=args.epochs or 1,
                                  seed=args.seed if args.init_seed is None else args.init_seed, log=pipe.log)
        else:
            result = pipe.train(args.model, args.out, epochs=args.epochs, dagger_rounds=args.dagger_rounds,
                                dagger_houses=args.dagger_houses, init_seed=args.init_seed,
                                look_aux=args.look_aux, crop_starts=args.crop_starts,
                                rl_iterations=args.rl_iterations, init=args.init)
    finally:
        if ray_executor is not None:
            ray_executor.close()  # shuts down the local Ray instance it started (a cluster is left running)
    result["args"] = {k: v for k, v in vars(args).items() if not k.startswith("_")}
    write_json(f"{args.out}/train.json", result)
    shown = (f"{k}={v:.3f}" if isinstance(v, (int, float)) else f"{k}={v}" for k, v in result["val"].items())
    print(f"wrote {result['checkpoint']}  ({', '.join(shown)})")
    return 0
