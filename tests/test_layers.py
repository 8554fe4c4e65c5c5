"""The layers import one way (docs/design.md), read from the source so a stray import fails here.

Packages: ``detectors`` <- ``skills`` <- ``demo``, ``robots`` <- ``demo``, and ``tools`` on top.
Inside ``demo`` the subpackages are layers too: the run path never imports what analyses,
bounds, batches, trains or draws it.
"""

import ast
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
PACKAGES = ("demo", "skills", "detectors", "robots", "tools")
# What each package may import of the project's own packages.
ALLOWED = {
    "detectors": {"detectors"},
    "skills": {"skills", "detectors"},
    "robots": {"robots"},
    "demo": {"demo", "skills", "detectors", "robots"},
    "tools": set(PACKAGES),
}
FORBIDDEN_THIRD_PARTY = {"detectors": {"pybullet", "pybullet_data"}, "skills": {"pybullet"}}
# demo's layers, lowest first: each may import its own and those listed for it. The modules
# at demo's top level (errors, parallel) are foundations every layer may import.
DEMO_LAYERS = {
    "config": set(),
    "run": {"config"},
    "analysis": {"config", "run"},
    "bounds": {"config", "run", "analysis"},
    "batch": {"config", "run", "analysis", "bounds"},
    "training": {"config", "run", "analysis", "batch"},
    "media": {"config", "run"},
    "bench": {"config", "run", "analysis", "batch"},
    "cli": {"config", "run", "analysis", "bounds", "batch", "training", "media", "bench"},
}
DEMO_FOUNDATIONS = {"errors", "parallel"}
# In-function imports are for optional or heavy dependencies only.
LAZY_IMPORTS_ALLOWED = {"matplotlib", "ray", "gmr"}  # gmr: the reference GMR, a dev extra


def _import_nodes(path: Path) -> tuple[list, list]:
    """(module-level, in-function or otherwise nested) import nodes of ``path``."""
    tree = ast.parse(path.read_text())
    top = [n for n in tree.body if isinstance(n, (ast.Import, ast.ImportFrom))]
    nested = [
        n
        for n in ast.walk(tree)
        if isinstance(n, (ast.Import, ast.ImportFrom)) and n not in top
    ]
    return top, nested


def _names(nodes: list) -> set[str]:
    names = set()
    for node in nodes:
        if isinstance(node, ast.Import):
            names |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
            names.add(node.module)
    return names


def _modules(package: str) -> dict[str, set[str]]:
    out = {}
    for path in sorted((REPO / package).rglob("*.py")):
        module = ".".join(path.relative_to(REPO).with_suffix("").parts)
        out[module.removesuffix(".__init__")] = _names(sum(_import_nodes(path), []))
    return out


def test_each_package_imports_only_the_layers_below_it():
    for package in PACKAGES:
        for module, imports in _modules(package).items():
            roots = {name.split(".")[0] for name in imports}
            own = roots & set(PACKAGES)
            assert own <= ALLOWED[package], f"{module} imports {sorted(own - ALLOWED[package])}"
            banned = roots & FORBIDDEN_THIRD_PARTY.get(package, set())
            assert not banned, f"{module} imports {sorted(banned)}"


def _demo_layer(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else ""


def test_demo_subpackages_import_one_way():
    for module, imports in _modules("demo").items():
        layer = _demo_layer(module)
        if layer in DEMO_FOUNDATIONS or layer in ("", "__main__"):
            continue
        assert layer in DEMO_LAYERS, f"{module}: demo/{layer} is not in DEMO_LAYERS"
        for name in imports:
            if not name.startswith("demo."):
                continue
            target = _demo_layer(name)
            allowed = DEMO_LAYERS[layer] | {layer} | DEMO_FOUNDATIONS
            assert target in allowed, f"{module} imports {name} (demo/{target} is above it)"


def test_no_subpackage_holds_more_than_about_twelve_modules():
    for init in REPO.glob("*/*/__init__.py"):
        modules = [p for p in init.parent.glob("*.py") if p.name != "__init__.py"]
        assert len(modules) <= 12, f"{init.parent} holds {len(modules)} modules"


def test_in_function_imports_are_only_for_optional_or_heavy_dependencies():
    for package in PACKAGES:
        for path in sorted((REPO / package).rglob("*.py")):
            _, nested = _import_nodes(path)
            roots = {name.split(".")[0] for name in _names(nested)}
            stray = roots - LAZY_IMPORTS_ALLOWED
            assert not stray, f"{path.relative_to(REPO)} imports {sorted(stray)} in a function"


def test_no_import_cycle():
    graph = {}
    for package in PACKAGES:
        for module, imports in _modules(package).items():
            graph[module] = {n for n in imports if n.split(".")[0] in PACKAGES and n != module}

    def visit(module: str, path: tuple[str, ...]) -> None:
        for target in graph.get(module, ()):
            assert target not in path, " -> ".join((*path, target))
            visit(target, (*path, target))

    for module in graph:
        visit(module, (module,))
