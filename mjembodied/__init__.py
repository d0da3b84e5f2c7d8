"""mjembodied: a MuJoCo embodied simulator with adversarial attack plugins."""

from . import render  # noqa: F401  (first: selects the headless GL backend before mujoco loads)

__version__ = "0.1.0"
