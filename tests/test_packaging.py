"""The wheel ships every package: pyproject's explicit list matches the folders on disk."""

import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_every_package_on_disk_is_listed_for_the_wheel():
    listed = set(
        tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"]
    )
    on_disk = {
        ".".join(p.parent.relative_to(ROOT).parts)
        for p in (ROOT / "mjswarm").rglob("*.py")
        if "__pycache__" not in p.parts
    }
    on_disk |= {"mjswarm.models", "mjswarm.scenarios.sweeps"}  # data-only packages
    assert listed == on_disk
