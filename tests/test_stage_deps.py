"""Every stage in dvc.yaml lists, as deps, every module of the package its command imports: the
module's file, or its subpackage's folder when the stage imports every module of it.

A module missing there would let a change to it go unseen by `dvc repro` and `dvc status`; a folder
listed for a stage that does not import all of it would rerun the stage for code it never runs.
"""

import ast
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parent.parent
STAGES = {
    name: stage.get("do", stage)  # a `foreach` stage's body, its `${key}` left as written
    for name, stage in yaml.safe_load((ROOT / "dvc.yaml").read_text())["stages"].items()
}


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


def needed_files(stage: str) -> set[str]:
    command = STAGES[stage]["cmd"].split()
    module = command[command.index("-m") + 1]
    return {
        file.relative_to(ROOT).as_posix()
        for file in imported_modules(module, set())
        if not only_a_docstring(file)  # pipeline/__init__.py counts: it registers the env
    }


def code_folders(stage: str) -> list[str]:
    return [dep for dep in STAGES[stage]["deps"] if dep.startswith("pipeline/") and (ROOT / dep).is_dir()]


@pytest.mark.parametrize("stage", sorted(STAGES))
def test_stage_deps_list_every_module_its_command_imports(stage):
    listed = set(STAGES[stage]["deps"])
    covered = {
        name
        for name in needed_files(stage)
        if name in listed or any(name.startswith(f"{folder}/") for folder in code_folders(stage))
    }
    assert sorted(needed_files(stage) - covered) == []


@pytest.mark.parametrize("stage", sorted(STAGES))
def test_a_stage_lists_a_code_folder_only_when_it_imports_all_of_it(stage):
    for folder in code_folders(stage):
        modules = {
            file.relative_to(ROOT).as_posix() for file in (ROOT / folder).rglob("*.py") if not only_a_docstring(file)
        }
        assert sorted(modules - needed_files(stage)) == [], f"{stage} lists {folder} but imports only part of it"


@pytest.mark.parametrize("stage", sorted(STAGES))
def test_stage_code_deps_exist(stage):
    missing = [dep for dep in STAGES[stage]["deps"] if dep.startswith("pipeline/") and not (ROOT / dep).exists()]
    assert missing == []
