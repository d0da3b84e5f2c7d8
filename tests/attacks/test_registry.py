"""The attack registry: built-ins, register, entry points (lazy, broken ones skipped)."""

from __future__ import annotations

import warnings
from importlib import metadata

import pytest

from mjembodied import attacks
from mjembodied.attacks import registry
from mjembodied.attacks.pgd import TexturePGD


@pytest.fixture
def clean_registry(monkeypatch):
    """Run a test against a registry copy, restored afterwards."""
    monkeypatch.setattr(registry, "_registry", dict(registry._registry))
    monkeypatch.setattr(registry, "_loaded", {})
    monkeypatch.setattr(registry, "_broken", {})
    monkeypatch.setattr(registry, "_entry_points_read", False)
    return registry


def test_builtins_load_by_name():
    names = attacks.available()
    assert "pgd" in names
    a = attacks.get("pgd", eps=8 / 255, steps=3, seed=1)
    assert isinstance(a, TexturePGD) and a.budget.levels == 8 and a.steps == 3 and a.seed == 1
    assert set(a.targets) <= {"qa", "nav", "evr"} and a.perturbs == ("texture",)
    for name in names:   # every built-in that loads is an Attack with its registry name
        assert attacks.attack_class(name).name == name


def test_unknown_name_suggests_the_nearest():
    with pytest.raises(ValueError, match="did you mean 'pgd'"):
        attacks.get("pgf")


def test_unknown_parameter_is_named():
    with pytest.raises(ValueError, match="unknown parameter 'alhpa'.*did you mean 'alpha'"):
        attacks.get("pgd", alhpa=0.1)


def test_register_class_and_module_path(clean_registry):
    class Mine(TexturePGD):
        name = "mine"

    attacks.register("mine", Mine)
    assert attacks.attack_class("mine") is Mine and "mine" in attacks.available()
    attacks.register("mine-path", "mjembodied.attacks.pgd:TexturePGD")
    assert attacks.attack_class("mine-path") is TexturePGD
    with pytest.raises(ValueError, match="module:Class"):
        attacks.register("bad", "no_colon_here")
    with pytest.raises(ValueError, match="Attack subclass"):
        attacks.register("bad", dict)


def test_broken_plugin_is_named_and_skipped(clean_registry):
    attacks.register("broken-one", "mjembodied.attacks.no_such_module:Nope")
    with pytest.warns(UserWarning, match="broken-one.*failed to load"):
        names = attacks.available()
    assert "broken-one" not in names and "pgd" in names
    assert "broken-one" in registry.broken()
    with pytest.raises(ImportError, match="broken-one"):
        attacks.get("broken-one")


def test_entry_points_are_read_lazily(clean_registry, monkeypatch):
    calls = []
    good = metadata.EntryPoint("ep-pgd", "mjembodied.attacks.pgd:TexturePGD", "mjembodied.attacks")
    bad = metadata.EntryPoint("ep-bad", "nowhere.at.all:Thing", "mjembodied.attacks")

    def fake_entry_points(group=None):
        calls.append(group)
        return [good, bad]

    monkeypatch.setattr(metadata, "entry_points", fake_entry_points)
    assert calls == []                      # nothing read until the registry is asked
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        names = attacks.available()
    assert calls == ["mjembodied.attacks"]
    assert "ep-pgd" in names and "ep-bad" not in names
    assert any("ep-bad" in str(w.message) for w in caught)
    attacks.available()
    assert calls == ["mjembodied.attacks"]  # read once
