"""Named agent models and their shipped checkpoints (``agents/checkpoints/<name>.pt``)."""

from __future__ import annotations

from pathlib import Path

from mjembodied.errors import did_you_mean

from .checkpoint import CheckpointError, load_checkpoint, model_classes

CHECKPOINT_DIR = Path(__file__).parent / "checkpoints"

# name → (model kind, config entries that define the architecture)
MODELS = {
    "pacman": ("navigator", {"encoder": "eqa_cnn", "memory": "lstm"}),
    "nav-gru": ("navigator", {"encoder": "eqa_cnn", "memory": "gru"}),
    "nav-react": ("navigator", {"encoder": "eqa_cnn", "memory": "none"}),
    "vis-vgg": ("navigator", {"encoder": "vgg", "memory": "lstm"}),
    "qa": ("qa", {"encoder": "eqa_cnn"}),
    "evr": ("evr", {"encoder": "eqa_cnn", "first_frame": True, "target_box": True}),
    "qa-question-only": ("qa-question-only", {"encoder": "eqa_cnn"}),
    # qa fine-tuned on noisy (GT) / attacked (AT) frames: `mjembodied train qa --noise-sigma | --adversarial`
    "qa-gt": ("qa", {"encoder": "eqa_cnn"}),
    "qa-at": ("qa", {"encoder": "eqa_cnn"}),
}
NAVIGATORS = tuple(n for n, (k, _) in MODELS.items() if k == "navigator")
ROBUST_FLAGS = {"qa-gt": "--noise-sigma 0.38", "qa-at": "--adversarial"}  # how `train qa` makes them
# name → the fine-tuned variants (same model kind and architecture) a checkpoint file loaded as
# ``load(name, path=...)`` may also hold: the benchmark's ``qa@runs/at/qa-at.pt`` answerers
VARIANTS = {"qa": ("qa-gt", "qa-at")}


def available() -> list[str]:
    """All model names ``load`` accepts (shipped or not)."""
    return list(MODELS)


def check_name(name: str) -> str:
    if name not in MODELS:
        hint = did_you_mean(name, MODELS)
        raise ValueError(f"unknown agent model {name!r}; {hint + ' ' if hint else ''}available: {', '.join(MODELS)}")
    return name


def build(name: str, words: list[str] | None = None, labels: list[str] | None = None, **config):
    """A fresh (untrained) model ``name`` for the given word / label vocabularies."""
    kind, arch = MODELS[check_name(name)]
    cfg = dict(arch, name=name, words=list(words or []), **config)
    if labels is not None:
        cfg["labels"] = list(labels)
    return model_classes()[kind](cfg)


def checkpoint_path(name: str) -> Path:
    return CHECKPOINT_DIR / f"{check_name(name)}.pt"


def load(name: str, path=None):
    """The trained model ``name`` from its shipped checkpoint, or from ``path``, frozen as a
    victim: eval mode and ``requires_grad=False`` on every parameter (gradients still flow to
    input frames; :meth:`~mjembodied.agents.base.EmbodiedModel.freeze_encoder` makes its heads
    trainable again for fine-tuning). A ``path`` given for ``qa`` may also hold one of its
    fine-tuned :data:`VARIANTS` (``qa-gt`` / ``qa-at``), returned as that model; any other
    config name is a :class:`CheckpointError`."""
    kind, arch = MODELS[check_name(name)]
    explicit = path is not None
    path = Path(path) if explicit else checkpoint_path(name)
    if not path.is_file():
        raise FileNotFoundError(
            f"no checkpoint for {name!r} at {path}; train one with "
            f"`mjembodied train {_task_of(kind)} {ROBUST_FLAGS.get(name, '--model ' + name)} --out DIR` "
            f"and copy DIR/{name}.pt there")
    allowed = (name, *VARIANTS.get(name, ())) if explicit else (name,)
    model, metrics = load_checkpoint(path, kind=kind, config=dict(arch))
    held = model.config.get("name")
    if held not in allowed:
        raise CheckpointError(f"checkpoint {path} config differs from the expected one in ['name']: "
                              f"name={held!r} (expected {' or '.join(map(repr, allowed))})")
    model.metrics = metrics
    return model.freeze()


def _task_of(kind: str) -> str:
    return {"navigator": "nav", "qa": "qa", "qa-question-only": "qa", "evr": "evr"}[kind]
