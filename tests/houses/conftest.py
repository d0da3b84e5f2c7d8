"""Houses built once per test session: fast seeds by default, many more under -m slow."""

from __future__ import annotations

import pytest

import mjembodied  # noqa: F401  (headless GL backend first)
import mujoco
from mjembodied import houses

# (seed, options): default draws plus the smallest and largest room counts
FAST_CASES = [(s, {}) for s in range(10)] + [(100, {"n_rooms": 3}), (101, {"n_rooms": 8})]
SLOW_CASES = [(s, {}) for s in range(200, 260)] + [(s, {"n_rooms": n}) for s, n in
                                                    zip(range(300, 312), [3, 4, 5, 6, 7, 8] * 2)]


class Built:
    """A generated and saved house: folder, house.json, plain-MuJoCo model and data."""

    def __init__(self, seed, options, root):
        self.seed, self.options = seed, options
        self.house = houses.generate(seed, **options)
        self.folder = self.house.save(root / f"h{seed}")
        self.info = houses.validate(self.folder)
        self.meta = self.info.meta
        self.model = mujoco.MjModel.from_xml_path(str(self.folder / "house.xml"))
        self.data = mujoco.MjData(self.model)
        mujoco.mj_forward(self.model, self.data)

    def __repr__(self):
        return f"house(seed={self.seed}, {self.options})"


@pytest.fixture(scope="session")
def built_fast(tmp_path_factory):
    root = tmp_path_factory.mktemp("houses_fast")
    return [Built(s, o, root) for s, o in FAST_CASES]


@pytest.fixture(scope="session")
def built_slow(tmp_path_factory):
    root = tmp_path_factory.mktemp("houses_slow")
    return [Built(s, o, root) for s, o in SLOW_CASES]
