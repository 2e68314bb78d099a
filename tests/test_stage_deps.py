"""Every stage in dvc.yaml lists, as deps, every module of the package its command imports.

A module missing there would let a change to it go unseen by `dvc repro` and `dvc status`.
"""

import ast
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parent.parent
STAGES = yaml.safe_load((ROOT / "dvc.yaml").read_text())["stages"]


def only_a_docstring(file: Path) -> bool:
    body = ast.parse(file.read_text()).body
    return all(isinstance(node, ast.Expr) and isinstance(node.value, ast.Constant) for node in body)


def module_file(module: str) -> Path | None:
    path = ROOT / Path(*module.split("."))
    for candidate in (path.with_suffix(".py"), path / "__init__.py"):
        if candidate.exists():
            return candidate
    return None


def imported_modules(module: str, seen: set[Path]) -> set[Path]:
    """The package's files that ``module`` imports, directly or not (``seen`` included)."""
    file = module_file(module)
    if file is None or file in seen:
        return seen
    seen.add(file)
    for node in ast.walk(ast.parse(file.read_text())):
        names = []
        if isinstance(node, ast.ImportFrom) and node.module:
            names = [node.module] + [f"{node.module}.{alias.name}" for alias in node.names]
        elif isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        for name in names:
            if name.split(".")[0] == "pipeline":
                parts = name.split(".")
                for i in range(1, len(parts) + 1):  # a package's __init__ runs too
                    imported_modules(".".join(parts[:i]), seen)
    return seen


@pytest.mark.parametrize("stage", sorted(STAGES))
def test_stage_deps_list_every_module_its_command_imports(stage):
    command = STAGES[stage]["cmd"].split()
    module = command[command.index("-m") + 1]
    needed = {
        file.relative_to(ROOT).as_posix()
        for file in imported_modules(module, set())
        if not only_a_docstring(file)  # pipeline/__init__.py counts: it registers the env
    }
    assert sorted(needed - set(STAGES[stage]["deps"])) == []
