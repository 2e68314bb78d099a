"""The lock file that .ci/setup installs from pins every dependency the project declares."""

import re
import tomllib

from conftest import ROOT


def name_of(requirement: str) -> str:
    return re.split(r"[\[<>=!~; ]", requirement, maxsplit=1)[0].lower().replace("_", "-")


def test_the_lock_file_pins_every_declared_dependency_exactly():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    extras = project["optional-dependencies"]
    declared = {name_of(r) for r in project["dependencies"] + extras["dev"] + extras["cluster"]}
    pinned = {}
    for line in (ROOT / "requirements.lock").read_text().splitlines():
        if line and not line.startswith("#"):
            name, version = line.split("==")
            pinned[name_of(name)] = version
    assert sorted(declared - set(pinned)) == []
    assert pinned["torch"] == "2.13.0"  # the CPU build on disk: an open pin pulls a CUDA build
