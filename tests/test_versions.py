"""The package versions a run records."""

from __future__ import annotations

from importlib import metadata
from pathlib import Path

from htspg.versions import VERSIONED_PACKAGES, package_versions


def test_the_installed_packages_and_their_versions() -> None:
    """Every package of the list that is installed, at its installed version (all six are
    in the dev environment); a package that is not installed is left out."""
    found = package_versions()
    assert list(found) == list(VERSIONED_PACKAGES)
    assert found == {name: metadata.version(name) for name in VERSIONED_PACKAGES}
    assert package_versions(("numpy", "no-such-package-htspg")) == {"numpy": found["numpy"]}


def test_the_reproduce_lock_pins_every_recorded_package() -> None:
    """constraints-reproduce.txt pins each package a run records, once, to an exact version."""
    lock = Path(__file__).resolve().parents[1] / "constraints-reproduce.txt"
    pins = {}
    for line in lock.read_text().splitlines():
        line = line.split("#", 1)[0].strip()
        if line:
            name, _, version = line.partition("==")
            assert version and name not in pins, line
            pins[name] = version
    assert set(VERSIONED_PACKAGES) <= set(pins)
