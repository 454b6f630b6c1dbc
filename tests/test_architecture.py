"""The module map of the house style, enforced: who may import whom, and where each library may be used."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parent.parent / "trajplan"

# module → the trajplan modules it may import (the package root only for __version__)
ALLOWED = {
    "__init__": set(),
    "errors": set(),
    "task": {"errors"},
    "robot": {"errors"},
    "dynamics": {"robot"},
    "profile": set(),
    "admissible": set(),
    "criterion": {"admissible"},
    "chromosome": {"profile"},
    "genetic": set(),
    "solution": set(),
    "solver": {
        "errors",
        "task",
        "robot",
        "dynamics",
        "profile",
        "admissible",
        "criterion",
        "chromosome",
        "genetic",
        "solution",
    },
    "output": {"__init__", "errors", "solution"},
    "plotting": {"solution"},
    "batch": {"__init__", "errors", "task", "robot", "solver", "output", "plotting", "solution"},
    "cli": {"__init__", "errors", "task", "robot", "solver", "output", "plotting", "solution", "batch", "dynamics"},
    "__main__": {"cli"},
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


def _imports(path: Path) -> set[str]:
    names = set()
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names.add(node.module)
            if node.module == "trajplan":
                names.update(f"trajplan.{alias.name}" for alias in node.names if alias.name != "__version__")
    return names


def _modules() -> list[str]:
    return sorted(p.stem for p in PACKAGE.glob("*.py"))


def test_every_module_is_on_the_map() -> None:
    assert set(_modules()) <= set(ALLOWED), set(_modules()) - set(ALLOWED)
    assert not FORBIDDEN_NAMES & set(_modules())


@pytest.mark.parametrize("module", _modules())
def test_imports_follow_the_module_map(module: str) -> None:
    for name in _imports(PACKAGE / f"{module}.py"):
        top = name.split(".")[0]
        if top == "trajplan":
            target = name.split(".")[1] if "." in name else "__init__"
            assert target in ALLOWED[module], f"trajplan/{module}.py imports {name}"
        elif top in RESTRICTED:
            assert module in RESTRICTED[top], f"trajplan/{module}.py imports {top}, allowed only in {RESTRICTED[top]}"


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
