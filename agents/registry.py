"""Named agent models and their shipped checkpoints (``agents/checkpoints/<name>.pt``)."""

from __future__ import annotations

from pathlib import Path

from mjembodied.errors import did_you_mean

from .checkpoint import load_checkpoint, model_classes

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
}
NAVIGATORS = tuple(n for n, (k, _) in MODELS.items() if k == "navigator")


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
    trainable again for fine-tuning)."""
    kind, arch = MODELS[check_name(name)]
    path = Path(path) if path is not None else checkpoint_path(name)
    if not path.is_file():
        raise FileNotFoundError(
            f"no checkpoint for {name!r} at {path}; train one with "
            f"`mjembodied train {_task_of(kind)} --model {name} --out DIR` and copy DIR/{name}.pt there")
    model, metrics = load_checkpoint(path, kind=kind, config=dict(arch, name=name))
    model.metrics = metrics
    return model.freeze()


def _task_of(kind: str) -> str:
    return {"navigator": "nav", "qa": "qa", "qa-question-only": "qa", "evr": "evr"}[kind]
