"""Package discovery: attacks/, agents/ and scenes_mjcf/ install as mjembodied.* (no top-level
``attacks`` or ``agents`` import name). Everything else is in pyproject.toml."""

from setuptools import find_packages, setup

ROOTS = {"mjembodied": "mjembodied", "mjembodied.attacks": "attacks",
         "mjembodied.agents": "agents", "mjembodied.scenes_mjcf": "scenes_mjcf"}

packages, package_dir = [], {}
for pkg, folder in ROOTS.items():
    package_dir[pkg] = folder
    packages.append(pkg)
    packages += [f"{pkg}.{sub}" for sub in find_packages(folder)]

setup(
    packages=packages,
    package_dir=package_dir,
    package_data={"mjembodied.scenes_mjcf": ["**/*"], "mjembodied.agents": ["checkpoints/*"],
                  "mjembodied.env": ["data/*.json"]},
    include_package_data=True,
)
