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
    "envs": {"config", "run"},
    "analysis": {"config", "run"},
    "bounds": {"config", "run", "analysis"},
    "batch": {"config", "run", "analysis", "bounds"},
    "training": {"config", "run", "analysis", "batch"},
    "media": {"config", "run"},
    "bench": {"config", "run", "envs", "analysis", "batch"},
    "cli": {
        "config",
        "run",
        "envs",
        "analysis",
        "bounds",
        "batch",
        "training",
        "media",
        "bench",
    },
}
DEMO_FOUNDATIONS = {"errors", "parallel"}
# In-function imports are for optional or heavy dependencies only.
# matplotlib and scikit-learn: heavy to import for a command that does not draw or fit;
# ray, gmr (the reference GMR) and fast_simplification: optional extras.
LAZY_IMPORTS_ALLOWED = {"matplotlib", "sklearn", "ray", "gmr", "fast_simplification"}
# robots/__init__.py imports pybullet in a function that silences its build banner on fd 2.
LAZY_IMPORT_EXCEPTIONS = {"robots/__init__.py": {"pybullet"}}


def _is_type_checking(node: ast.AST) -> bool:
    return isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test)


def _import_nodes(path: Path) -> tuple[list, list]:
    """(imports run when the module loads, imports inside functions) of ``path``; imports
    under ``if TYPE_CHECKING:`` are for annotations only and count as neither."""
    tree = ast.parse(path.read_text())
    typing_only = {
        id(n) for block in ast.walk(tree) if _is_type_checking(block) for n in ast.walk(block)
    }
    in_functions = {
        id(n)
        for fn in ast.walk(tree)
        if isinstance(fn, (ast.FunctionDef, ast.AsyncFunctionDef))
        for n in ast.walk(fn)
    }
    imports = [
        n
        for n in ast.walk(tree)
        if isinstance(n, (ast.Import, ast.ImportFrom)) and id(n) not in typing_only
    ]
    return (
        [n for n in imports if id(n) not in in_functions],
        [n for n in imports if id(n) in in_functions],
    )


def _names(nodes: list) -> set[str]:
    """The modules imported: ``from pkg import mod`` names ``pkg.mod`` where that is a module
    of the project, else ``pkg``."""
    names = set()
    for node in nodes:
        if isinstance(node, ast.Import):
            names |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
            for alias in node.names:
                sub = f"{node.module}.{alias.name}"
                names.add(sub if sub in MODULES else node.module)
    return names


def _module_name(path: Path) -> str:
    return ".".join(path.relative_to(REPO).with_suffix("").parts).removesuffix(".__init__")


MODULES = {_module_name(p) for package in PACKAGES for p in (REPO / package).rglob("*.py")}


def _modules(package: str) -> dict[str, set[str]]:
    out = {}
    for path in sorted((REPO / package).rglob("*.py")):
        out[_module_name(path)] = _names(sum(_import_nodes(path), []))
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
            allowed = LAZY_IMPORTS_ALLOWED | LAZY_IMPORT_EXCEPTIONS.get(
                path.relative_to(REPO).as_posix(), set()
            )
            stray = roots - allowed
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
