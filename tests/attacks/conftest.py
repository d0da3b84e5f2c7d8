"""Shared fixtures for the attack tests: real recorded episodes in the tiny fixture house.

``qa_scene`` (session-scoped): an oracle EQA episode (seed 0, T-4, 48² frames) attacked
against the shipped ``qa`` model — the scene ``mjembodied.attacks.registry.check_scene``
builds, shared with every test that asks for it. Tests must not mutate it (attacks never do:
the scene holds a private model copy).
"""

from __future__ import annotations

import pytest
import torch

torch.set_num_threads(1)


@pytest.fixture(scope="session")
def qa_scene():
    from mjembodied.attacks.registry import check_scene
    return check_scene("qa")
