"""The module map of the house style, enforced: who may import whom, and where each library may be used."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parent.parent / "trajplan"

# module → the trajplan modules it may import at its top level (the package root only for __version__)
ALLOWED = {
    "__init__": {"errors"},
    "errors": set(),
    "task": {"errors"},
    "robot": {"errors"},
    "dynamics": {"robot"},
    "collision": {"robot", "dynamics"},
    "profile": set(),
    "admissible": set(),
    "criterion": {"admissible"},
    "chromosome": {"profile"},
    "genetic": set(),
    "local": set(),
    "problem": {"errors", "task", "robot", "dynamics", "admissible", "collision"},
    "budget": {"errors", "task"},
    "solution": {"admissible", "collision", "dynamics", "profile", "problem", "robot", "task"},
    "refinement": {
        "profile",
        "admissible",
        "criterion",
        "dynamics",
        "problem",
        "local",
        "solution",
        "errors",
        "collision",
    },
    "solver": {
        "collision",
        "errors",
        "task",
        "robot",
        "dynamics",
        "profile",
        "admissible",
        "criterion",
        "chromosome",
        "genetic",
        "local",
        "problem",
        "refinement",
        "solution",
    },
    "plotting": {"errors", "solution", "dynamics", "collision"},
    "output": {"__init__", "errors", "admissible", "collision", "profile", "task", "solution", "plotting"},
    "verification": {
        "errors",
        "admissible",
        "collision",
        "problem",
        "profile",
        "robot",
        "solution",
        "solver",
        "output",
    },
    "export": {"errors", "solution"},
    "summary": set(),
    "batch": {"__init__", "errors", "task", "robot", "problem", "solver", "solution", "output", "plotting", "summary"},
    "cli": {
        "__init__",
        "errors",
        "task",
        "robot",
        "dynamics",
        "admissible",
        "problem",
        "solution",
        "solver",
        "output",
        "export",
        "verification",
        "plotting",
        "summary",
        "batch",
        "budget",
    },
    "__main__": {"cli"},
}
# Imports inside a function body (or for type names only, under TYPE_CHECKING) that point downstream: only the
# facades of the public API may have them, never at import time. `trajplan/__init__.py` loads the API lazily;
# `Solution`'s convenience methods (save, plot, verify) call the writers and the verifier downstream of it.
DEFERRED = {
    "__init__": {"task", "robot", "dynamics", "admissible", "solution", "solver", "output", "export", "verification"},
    "solution": {"output", "solver", "verification"},
}
# third-party library → the only modules that may import it (numpy and scipy: anywhere)
RESTRICTED = {
    "yourdfpy": {"robot"},
    "lxml": {"robot"},
    "h5py": {"output"},
    "matplotlib": {"plotting"},
    "typer": {"cli"},
    "rich": {"cli"},
    "tomllib": {"task"},
    "tomli": {"task"},
    "dask": {"batch"},
    "distributed": {"batch"},
}
FORBIDDEN_NAMES = {"utils", "helpers", "common"}


def _names(node: ast.Import | ast.ImportFrom) -> set[str]:
    if isinstance(node, ast.Import):
        return {alias.name for alias in node.names}
    if node.level != 0 or not node.module:
        return set()
    names = {node.module}
    if node.module == "trajplan":
        names.update(f"trajplan.{alias.name}" for alias in node.names if alias.name != "__version__")
    return names


def _imports(path: Path) -> tuple[set[str], set[str]]:
    """The modules ``path`` imports when it is loaded, and those it imports later (in functions, for types)."""
    tree = ast.parse(path.read_text(), filename=str(path))
    top, deferred = set(), set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import | ast.ImportFrom):
            deferred |= _names(node)
    for node in tree.body:  # module level, outside `if TYPE_CHECKING:`
        if isinstance(node, ast.Import | ast.ImportFrom):
            top |= _names(node)
        elif isinstance(node, ast.Try):
            for inner in node.body + [h for handler in node.handlers for h in handler.body]:
                if isinstance(inner, ast.Import | ast.ImportFrom):
                    top |= _names(inner)
    return top, deferred - top


def _target(name: str) -> str:
    return name.split(".")[1] if "." in name else "__init__"


def _modules() -> list[str]:
    return sorted(p.stem for p in PACKAGE.glob("*.py"))


def test_every_module_is_on_the_map() -> None:
    assert set(_modules()) <= set(ALLOWED), set(_modules()) - set(ALLOWED)
    assert not FORBIDDEN_NAMES & set(_modules())


@pytest.mark.parametrize("module", _modules())
def test_imports_follow_the_module_map(module: str) -> None:
    top, deferred = _imports(PACKAGE / f"{module}.py")
    for name in top | deferred:
        root = name.split(".")[0]
        if root == "trajplan":
            target = _target(name)
            allowed = ALLOWED[module] | (DEFERRED.get(module, set()) if name in deferred else set())
            assert target in allowed, f"trajplan/{module}.py imports {name}"
        elif root in RESTRICTED:
            assert module in RESTRICTED[root], (
                f"trajplan/{module}.py imports {root}, allowed only in {RESTRICTED[root]}"
            )


def test_the_module_map_is_one_way() -> None:
    # Top-level imports form no cycle: each module's allowed imports are modules listed before it. The package
    # root is the exception both ways: it imports only `errors` (which imports nothing), others only __version__.
    order = list(ALLOWED)
    for module, allowed in ALLOWED.items():
        if module == "__init__":
            assert allowed == {"errors"} and not ALLOWED["errors"]
            continue
        later = {m for m in allowed if order.index(m) > order.index(module) and m != "__init__"}
        assert not later, f"{module} may import {later}, listed after it"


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
