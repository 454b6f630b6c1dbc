"""The house, enforced: packages that are the method's layers, each importing only what stands below it.

Every import counts, wherever it stands (module level, inside a function, under TYPE_CHECKING): there is no list of
deferred imports that may point up. Inside a package, its modules have an order of their own. Third-party libraries
are imported only where the module map puts them.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parent.parent / "trajplan"

# The layers, bottom first: a module may import modules of its own layer listed before it, and any of a lower one.
LAYERS: list[tuple[str, list[str]]] = [
    ("errors", ["errors"]),
    ("files", ["files"]),  # a user's input file opened and read, bounded
    ("terms", ["terms"]),
    ("method", ["profile", "admissible", "criterion", "chromosome", "genetic", "local"]),
    ("robot", ["model", "spheres", "chain", "urdf", "meshes", "dynamics", "collision"]),
    ("problem", ["spec", "scene", "bind"]),
    ("plan", ["solution", "stage", "limits", "evaluate", "route", "refine", "solve", "budget", "verify"]),
    ("plots", ["style", "series", "arm", "figures"]),
    ("io", ["expression", "fields", "moveit", "toml_task", "atomic", "hdf5", "result", "export"]),
    ("batch", ["summary", "jobs", "workers", "schedule"]),
    ("facade", ["facade"]),  # trajplan/__init__.py: the functions a notebook and the command line call
    ("cli", ["app", "solve", "results", "batch", "__init__"]),
    ("__main__", ["__main__"]),
]
# third-party library → the packages (or modules) that may import it (numpy and scipy: anywhere)
RESTRICTED = {
    "yourdfpy": {"robot.urdf", "robot.chain", "robot.meshes"},  # meshes: its filename resolution
    "trimesh": {"robot.spheres", "robot.meshes"},  # comes with yourdfpy: reading meshes, splitting triangles
    "lxml": {"robot.urdf", "io.moveit"},  # the URDF, and the SRDF beside MoveIt's other files
    "h5py": {"io.hdf5"},
    "matplotlib": {"plots", "facade"},  # the facade names Figure for its type hints only
    "typer": {"cli"},
    "rich": {"cli"},
    "tomllib": {"io.toml_task"},
    "tomli": {"io.toml_task"},
    "yaml": {"io.moveit"},
    "threadpoolctl": {"plan.solve"},
    "dask": {"batch.workers"},
    "distributed": {"batch.workers"},
}
FORBIDDEN_NAMES = {"utils", "helpers", "common"}


def _key(path: Path) -> str:
    """``method.profile`` for trajplan/method/profile.py; ``facade`` for trajplan/__init__.py."""
    parts = path.relative_to(PACKAGE).with_suffix("").parts
    if parts == ("__init__",):
        return "facade"
    return ".".join(parts)


def _rank(key: str) -> tuple[int, int]:
    """The (layer, place in the layer) of a module key (``errors``, ``method.profile``, ``cli.__init__``)."""
    layer, _, module = key.partition(".")
    module = module or layer
    for i, (name, modules) in enumerate(LAYERS):
        if name == layer:
            return i, modules.index(module)
    raise KeyError(key)


def _target(name: str) -> str | None:
    """The module key an imported name points at: ``trajplan.plan.solve`` → ``plan.solve``; ``trajplan`` → facade."""
    parts = name.split(".")
    if parts[0] != "trajplan":
        return None
    if len(parts) == 1:
        return "facade"
    if parts[1] in ("errors", "files", "terms", "__main__"):
        return parts[1]
    if len(parts) == 2:  # a package itself: its __init__
        return f"{parts[1]}.__init__" if parts[1] == "cli" else None
    return f"{parts[1]}.{parts[2]}"


def _imports(path: Path) -> set[str]:
    """Every module ``path`` imports, anywhere in it; ``from trajplan.x import y`` counts ``trajplan.x.y`` when y is
    a module of package x."""
    tree = ast.parse(path.read_text(), filename=str(path))
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names |= {alias.name for alias in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            folder = PACKAGE.parent / node.module.replace(".", "/")
            modules = {f"{node.module}.{a.name}" for a in node.names if (folder / f"{a.name}.py").is_file()}
            names |= modules if len(modules) == len(node.names) else {node.module, *modules}
    return names


def _modules() -> list[Path]:
    return sorted(PACKAGE.rglob("*.py"))


def test_every_module_is_on_the_map() -> None:
    for path in _modules():
        key = _key(path)
        if path.name == "__init__.py" and key not in ("facade", "cli.__init__"):
            assert len(path.read_text().splitlines()) <= 3, f"{key}: a package's __init__ holds its docstring only"
            continue
        _rank(key)  # raises KeyError for a module the map does not place
        assert path.stem not in FORBIDDEN_NAMES


@pytest.mark.parametrize("path", _modules(), ids=_key)
def test_imports_only_run_down_the_layers(path: Path) -> None:
    key = _key(path)
    if path.name == "__init__.py" and key not in ("facade", "cli.__init__"):
        return
    here = _rank(key)
    layer = key.partition(".")[0]
    for name in _imports(path):
        target = _target(name)
        if target is not None:
            there = _rank(target)
            assert there < here, f"trajplan/{path.relative_to(PACKAGE)} imports {name}, which does not stand below it"
        root = name.split(".")[0]
        if root in RESTRICTED:
            allowed = RESTRICTED[root]
            assert key in allowed or layer in allowed, f"{key} imports {root}, allowed only in {sorted(allowed)}"


def test_no_circle_between_packages() -> None:
    # Implied by the order above, checked directly on the drawn graph: no package reaches one that reaches it back.
    edges: dict[str, set[str]] = {}
    for path in _modules():
        source = _key(path).partition(".")[0]
        for name in _imports(path):
            target = _target(name)
            if target is not None and target.partition(".")[0] != source:
                edges.setdefault(source, set()).add(target.partition(".")[0])

    def reaches(a: str, b: str, seen: frozenset[str] = frozenset()) -> bool:
        return any(n == b or (n not in seen and reaches(n, b, seen | {n})) for n in edges.get(a, ()))

    circles = [(a, b) for a in edges for b in edges[a] if reaches(b, a)]
    assert not circles


def test_the_project_never_names_the_shared_folder() -> None:
    root = PACKAGE.parent
    offenders = [
        str(p.relative_to(root))
        for p in root.rglob("*")
        if p.is_file()
        and p.suffix in {".py", ".md", ".toml", ".urdf", ".json", ".txt", ""}
        and ".git" not in p.parts
        and "outputs" not in p.parts
        and p.name != Path(__file__).name
        and ("../shared" in p.read_text(errors="ignore") or "SPEC.md" in p.read_text(errors="ignore"))
    ]
    assert not offenders
