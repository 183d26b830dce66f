"""The import layers of ARCHITECTURE.md ("Layers"), checked on every import in ``blend_rl/``.

Every ``import`` / ``from ... import`` statement is read with ``ast`` (module level and inside functions, classes and
``if TYPE_CHECKING`` blocks alike), each module is given its layer, and an edge fails when it goes against the
layers or closes a cycle. A string that is exactly a module's name (``"blend_rl.drum.task:TASK"``, what
``importlib`` would import) counts as an import too, outside the registrations listed in
:data:`STRING_REGISTRATIONS`, so that the layers cannot be bypassed by importing by name.
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "blend_rl"

#: Layer of a module: the first prefix that matches (a prefix matches the module itself and its submodules).
LAYER_OF = (
    ("blend_rl.envs.drumkit", "drumkit_env"),  # the drum kit env's own package
    ("blend_rl.envs", "envs"),
    ("blend_rl.shaping", "shaping"),
    ("blend_rl.tabular", "tabular"),
    ("blend_rl.neural", "neural"),
    ("blend_rl.drum", "drum"),
    ("blend_rl.experiments.drum_trajopt", "experiments"),  # the drum application's runner (and evaluate.py's)
    ("blend_rl.experiments", "runners"),  # the generic runners: taxi_blend, neural, neural_blend
    ("blend_rl.versioned", "base"),  # the versioned-file helper every file format uses
    *(
        (f"blend_rl.{m}", "base")
        for m in ("errors", "paths", "config", "curves", "video", "logging", "run_folder", "promp", "device", "resume")
    ),
    *((f"blend_rl.{m}", "entry") for m in ("run", "report", "cli", "validate", "callbacks", "schema")),
    ("blend_rl", "entry"),  # the package root: `import blend_rl` registers the env and the tasks
)

#: What each layer may import besides itself. Generic layers (base, envs, shaping, tabular, neural, and the generic
#: runners) never see the drum application (``drum``) or its env (``drumkit_env``); the drum kit env never sees
#: ``drum``; a task reaches the generic loop through :mod:`blend_rl.neural.task` only.
MAY_IMPORT = {
    "base": set(),
    "envs": {"base"},
    "drumkit_env": {"base", "envs"},
    "shaping": {"base", "envs"},
    "tabular": {"base", "envs", "shaping"},
    "neural": {"base", "envs", "shaping"},
    "drum": {"base", "envs", "drumkit_env", "shaping", "tabular", "neural"},
    "runners": {"base", "envs", "shaping", "tabular", "neural"},
    "experiments": {"base", "envs", "drumkit_env", "shaping", "tabular", "neural", "drum", "runners"},
    "entry": {"base", "envs", "drumkit_env", "shaping", "tabular", "neural", "drum", "runners", "experiments"},
}

#: Edges still against the layers, each with its reason; the test fails once one is gone (then delete it here).
KNOWN_EXCEPTIONS: dict[tuple[str, str], str] = {}

#: Modules that may name a higher layer's module in a string (a registration by entry point, imported on use).
STRING_REGISTRATIONS = {
    ("blend_rl.envs", "blend_rl.envs.drumkit.env"): "gymnasium registration of blend_rl/DrumKit-v0",
    ("blend_rl", "blend_rl.drum.task"): "the drum kit's task of the neural loop (blend_rl.neural.task)",
}

_MODULE_STRING = re.compile(r"blend_rl(\.\w+)+(:\w+)?")


def _modules(root: Path) -> dict[str, Path]:
    out = {}
    for path in sorted(root.rglob("*.py")):
        parts = list(path.relative_to(root.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = path
    return out


def _owner(name: str, modules: dict[str, Path]) -> str | None:
    """The module that ``name`` (a module, or a module's attribute) lives in."""
    while name and name not in modules:
        name = name.rpartition(".")[0]
    return name or None


def layer(module: str) -> str:
    for prefix, name in LAYER_OF:
        if module == prefix or module.startswith(prefix + "."):
            return name
    raise AssertionError(f"{module} has no layer: add it to LAYER_OF in tests/test_layers.py (and ARCHITECTURE.md)")


def _type_checking_only(tree: ast.AST) -> set[int]:
    """ids of the nodes inside ``if TYPE_CHECKING:`` blocks (imports for annotations: never executed)."""
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and getattr(node.test, "id", getattr(node.test, "attr", None)) == "TYPE_CHECKING":
            out.update(id(n) for stmt in node.body for n in ast.walk(stmt))
    return out


def imports(root: Path = PACKAGE, *, annotations: bool = True) -> dict[str, dict[str, int]]:
    """``{module: {imported blend_rl module: line}}`` over every import statement and module-naming string
    (``annotations=False``: without the ``if TYPE_CHECKING:`` imports, i.e. what can run)."""
    modules = _modules(root)
    graph: dict[str, dict[str, int]] = {}
    for module, path in modules.items():
        package = module if path.name == "__init__.py" else module.rpartition(".")[0]
        edges: dict[str, int] = {}
        tree = ast.parse(path.read_text(), str(path))
        skip = set() if annotations else _type_checking_only(tree)

        def add(name: str, line: int, module: str = module, edges: dict = edges) -> None:
            target = _owner(name, modules)
            if target is not None and target != module:
                edges.setdefault(target, line)

        for node in ast.walk(tree):
            if id(node) in skip:
                continue
            if isinstance(node, ast.Import):
                for alias in node.names:
                    if alias.name.split(".")[0] == "blend_rl":
                        add(alias.name, node.lineno)
            elif isinstance(node, ast.ImportFrom):
                if node.level:  # relative: from the module's own package upwards
                    base = package.split(".")[: len(package.split(".")) - node.level + 1]
                    source = ".".join(base + ([node.module] if node.module else []))
                else:
                    source = node.module or ""
                if source.split(".")[0] != "blend_rl":
                    continue
                for alias in node.names:  # `from blend_rl import run_folder`: the submodule itself
                    full = f"{source}.{alias.name}"
                    add(full if full in modules else source, node.lineno)
            elif (
                isinstance(node, ast.Constant) and isinstance(node.value, str) and _MODULE_STRING.fullmatch(node.value)
            ):
                target = node.value.partition(":")[0]  # a module by its full name (not a file format's name)
                if target in modules and (module, target) not in STRING_REGISTRATIONS:
                    add(target, node.lineno)
        graph[module] = edges
    return graph


def layer_violations(graph: dict[str, dict[str, int]]) -> list[str]:
    out = []
    for module, edges in sorted(graph.items()):
        mine = layer(module)
        for target, line in sorted(edges.items()):
            theirs = layer(target)
            if theirs != mine and theirs not in MAY_IMPORT[mine] and (module, target) not in KNOWN_EXCEPTIONS:
                out.append(f"{module} (layer {mine}, line {line}) imports {target} (layer {theirs})")
    return out


def cycles(graph: dict[str, dict[str, int]]) -> list[list[str]]:
    """Every strongly connected set of modules of more than one (Tarjan), each as one cycle through it."""
    index, low, stack, on, out = {}, {}, [], set(), []
    edges = {m: [t for t in e if t in graph and (m, t) not in KNOWN_EXCEPTIONS] for m, e in graph.items()}

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in edges[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                out.append(_cycle_through(sorted(component), edges))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def _cycle_through(component: list[str], edges: dict[str, list[str]]) -> list[str]:
    """A shortest path from the component's first module back to itself (breadth first inside the component)."""
    start, inside = component[0], set(component)
    paths = {start: [start]}
    queue = [start]
    while queue:
        v = queue.pop(0)
        for w in edges[v]:
            if w == start:
                return paths[v] + [start]
            if w in inside and w not in paths:
                paths[w] = paths[v] + [w]
                queue.append(w)
    raise AssertionError("unreachable: a strongly connected component has a cycle")


def test_every_module_has_a_layer():
    for module in _modules(PACKAGE):
        layer(module)  # raises naming the module


def test_imports_follow_the_layers():
    bad = layer_violations(imports())
    assert not bad, "imports against the layers (ARCHITECTURE.md, Layers):\n" + "\n".join(bad)


def test_no_import_cycles():
    found = cycles(imports())
    assert not found, "import cycles:\n" + "\n".join(" -> ".join(c) for c in found)


def test_known_exceptions_still_exist():
    graph = imports()
    stale = [f"{a} -> {b}" for a, b in KNOWN_EXCEPTIONS if b not in graph.get(a, {})]
    assert not stale, f"no longer imported, delete from KNOWN_EXCEPTIONS: {stale}"


def reachable(graph: dict[str, dict[str, int]], start: str) -> set[str]:
    """Every module that importing ``start`` can import (its edges, and the packages above each module)."""
    seen, todo = set(), [start]
    while todo:
        v = todo.pop()
        if v in seen:
            continue
        seen.add(v)
        parents = [".".join(v.split(".")[:i]) for i in range(1, v.count(".") + 1)]
        todo += [w for w in [*graph.get(v, {}), *parents] if w in graph]
    return seen


def test_playing_a_policy_does_not_import_the_optimiser():
    """drum/policy.py (validation, evaluate.py's policy branch, the shipped policy) plays through drum/playback.py."""
    graph = imports(annotations=False)
    assert "blend_rl.drum.trajopt.objective" in reachable(graph, "blend_rl.experiments.drum_trajopt")  # the check sees
    found = sorted(m for m in reachable(graph, "blend_rl.drum.policy") if m.startswith("blend_rl.drum.trajopt"))
    assert found == [], f"importing blend_rl.drum.policy can import the trajectory optimiser: {found}"


def test_loading_a_policy_does_not_import_training():
    """neural/saved_policy.py (policy.pt, load_policy) stands on neural/files.py, not on the training checkpoints or
    the loop: neural/checkpoint.py re-exports it, so the edge may only go that way."""
    graph = imports(annotations=False)
    assert "blend_rl.neural.saved_policy" in graph["blend_rl.neural.checkpoint"]  # the check sees the re-export
    seen, todo = set(), ["blend_rl.neural.saved_policy"]  # its own imports, transitively (not the lazy package
    while todo:  # __init__'s, which names every public module)
        v = todo.pop()
        if v not in seen:
            seen.add(v)
            todo += list(graph.get(v, {}))
    found = sorted(seen & {"blend_rl.neural.checkpoint", "blend_rl.neural.loop"})
    assert found == [], f"importing blend_rl.neural.saved_policy imports training modules: {found}"


@pytest.mark.parametrize(
    "source, problem",
    [
        (
            "from blend_rl.drum.config import drumkit_options\n",
            "blend_rl.neural.x (layer neural, line 1) imports blend_rl.drum.config (layer drum)",
        ),
        (
            "def f():\n    import blend_rl.envs.drumkit.wam\n",
            "blend_rl.neural.x (layer neural, line 2) imports blend_rl.envs.drumkit.wam (layer drumkit_env)",
        ),
        (
            "X = 'blend_rl.drum.task:TASK'\n",
            "blend_rl.neural.x (layer neural, line 1) imports blend_rl.drum.task (layer drum)",
        ),
    ],
)
def test_a_back_edge_is_named(tmp_path, source, problem):
    """The checker itself: a function-level or by-name import of the application from generic code is caught."""
    root = tmp_path / "blend_rl"
    for rel in (
        "__init__.py",
        "neural/__init__.py",
        "drum/__init__.py",
        "drum/config.py",
        "drum/task.py",
        "envs/__init__.py",
        "envs/drumkit/__init__.py",
        "envs/drumkit/wam.py",
    ):
        (root / rel).parent.mkdir(parents=True, exist_ok=True)
        (root / rel).write_text("")
    (root / "neural" / "x.py").write_text(source)
    assert layer_violations(imports(root)) == [problem]


def test_a_cycle_is_named(tmp_path):
    root = tmp_path / "blend_rl"
    (root / "neural").mkdir(parents=True)
    (root / "__init__.py").write_text("")
    (root / "neural" / "__init__.py").write_text("")
    (root / "neural" / "a.py").write_text("from blend_rl.neural.b import f\n")
    (root / "neural" / "b.py").write_text("def f():\n    from blend_rl.neural import a\n")
    assert cycles(imports(root)) == [["blend_rl.neural.a", "blend_rl.neural.b", "blend_rl.neural.a"]]
