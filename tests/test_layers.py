"""The layers import one way (DESIGN.md): read from the source, so a stray import fails here."""

import ast
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
PACKAGES = ("demo", "skills", "detectors", "robots")
# What each package may import of the project's own packages.
ALLOWED = {
    "detectors": {"detectors"},
    "skills": {"skills", "detectors"},
    "robots": {"robots"},
    "demo": set(PACKAGES),
}
FORBIDDEN_THIRD_PARTY = {"detectors": {"pybullet", "pybullet_data"}, "skills": {"pybullet"}}


def _imports(path: Path) -> set[str]:
    """Top-level modules ``path`` imports (module level and inside functions)."""
    names = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
            names.add(node.module)
    return names


def _modules(package: str) -> dict[str, set[str]]:
    out = {}
    for path in sorted((REPO / package).rglob("*.py")):
        module = ".".join(path.relative_to(REPO).with_suffix("").parts)
        out[module.removesuffix(".__init__")] = _imports(path)
    return out


def test_each_package_imports_only_the_layers_below_it():
    for package in PACKAGES:
        for module, imports in _modules(package).items():
            roots = {name.split(".")[0] for name in imports}
            own = roots & set(PACKAGES)
            assert own <= ALLOWED[package], f"{module} imports {sorted(own - ALLOWED[package])}"
            banned = roots & FORBIDDEN_THIRD_PARTY.get(package, set())
            assert not banned, f"{module} imports {sorted(banned)}"


def test_demo_has_no_import_cycle():
    graph = {
        module: {n for n in imports if n.startswith("demo.") and n != module}
        for module, imports in _modules("demo").items()
    }

    def visit(module: str, path: tuple[str, ...]) -> None:
        for target in graph.get(module, ()):
            assert target not in path, " -> ".join((*path, target))
            visit(target, (*path, target))

    for module in graph:
        visit(module, (module,))
