"""The package's layers: each subpackage imports only from the layers below it, and no module imports
itself back through others (every import counts: at the top, inside a function, for type checking).

The import graph is read from the source with ``ast`` (the same reading as the stage-deps test), so a
new import that runs back up, or closes a loop, fails here before anyone has to draw the graph.
"""

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PACKAGE = ROOT / "pipeline"

# Bottom to top. A module may import from its own layer and from any layer below.
LAYERS = (
    ("core",),  # errors, digests, processes, whole-folder outputs
    ("grid",),  # the 3x3 regions and routes
    ("language",),  # words, the paper's suites in them, fonts
    ("config",),  # params.yaml's typed view, the learner registry
    ("lander",),  # the env, its reward, the pilot, the episode loop
    ("embedding",),  # the encoders, the guided observation, the pair tables
    ("evaluation",),  # policies, suites flown and scored, one flight
    ("training",),  # agents, their training envs, checkpoints, shipping
    ("results",),  # compare, bench, plots
    ("stages",),  # one module per DVC stage
    ("cluster",),  # a sweep of experiments on a Ray cluster
    ("cli", "__main__", "add_language"),  # the command line, and its commands that run stages' code
)


def module_name(file: Path) -> str:
    parts = file.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


MODULES = {module_name(file): file for file in sorted(PACKAGE.rglob("*.py"))}


def imports(module: str) -> set[str]:
    """The package's modules that ``module`` imports anywhere in its source."""
    found = set()
    for node in ast.walk(ast.parse(MODULES[module].read_text(encoding="utf-8"))):
        names = []
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names = [f"{node.module}.{alias.name}" for alias in node.names] + [node.module]
        elif isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        for name in names:
            # `from pipeline.core import outputs` names the module pipeline.core.outputs
            while name and name not in MODULES:
                name = name.rpartition(".")[0]
            if name and name != "pipeline" and name != module:
                found.add(name)
    return found


GRAPH = {module: imports(module) for module in MODULES}


def layer(module: str) -> int | None:
    """The index of ``module``'s layer; None for the package root (it only registers the env)."""
    if module == "pipeline":
        return None
    top = module.split(".")[1]
    return next(i for i, names in enumerate(LAYERS) if top in names)


def test_every_subpackage_and_top_module_has_a_layer():
    tops = {module.split(".")[1] for module in MODULES if module != "pipeline"}
    assert sorted(tops - {name for names in LAYERS for name in names}) == []


@pytest.mark.parametrize("module", sorted(MODULES))
def test_no_import_runs_back_up(module):
    if layer(module) is None:
        return
    upward = sorted(target for target in GRAPH[module] if layer(target) is not None and layer(target) > layer(module))
    assert upward == [], f"{module} (layer {LAYERS[layer(module)]}) imports from a higher layer: {upward}"


def test_no_import_loops():
    """Depth-first search for a back edge over the whole graph; the loop is named if there is one."""
    state: dict[str, int] = {}  # 1: on the current path, 2: done
    path: list[str] = []

    def visit(module: str) -> list[str] | None:
        state[module] = 1
        path.append(module)
        for target in sorted(GRAPH[module]):
            if state.get(target) == 1:
                return path[path.index(target) :] + [target]
            if target not in state and (loop := visit(target)):
                return loop
        state[module] = 2
        path.pop()
        return None

    for module in sorted(GRAPH):
        if module not in state and (loop := visit(module)):
            pytest.fail(" -> ".join(loop))


def test_the_graph_reader_sees_a_loop_and_an_upward_import(tmp_path, monkeypatch):
    """The checks above could pass on a reader that sees no edges: two made-up modules prove it can fail."""
    low, high = tmp_path / "pipeline" / "core", tmp_path / "pipeline" / "training"
    low.mkdir(parents=True)
    high.mkdir(parents=True)
    (low / "a.py").write_text("def f():\n    from pipeline.training.b import g\n")
    (high / "b.py").write_text("from pipeline.core import a\n")
    monkeypatch.setattr(__import__(__name__), "ROOT", tmp_path)
    modules = {module_name(file): file for file in sorted((tmp_path / "pipeline").rglob("*.py"))}
    monkeypatch.setattr(__import__(__name__), "MODULES", modules)
    assert imports("pipeline.core.a") == {"pipeline.training.b"}
    assert imports("pipeline.training.b") == {"pipeline.core.a"}
    assert layer("pipeline.training.b") > layer("pipeline.core.a")
