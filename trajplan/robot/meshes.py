"""A link's collision meshes read and covered by spheres (`trajplan.robot.spheres`), once per mesh: the fits cached by
the mesh file's SHA-256, its scale and the sphere count, and stored in a result as JSON (README §Via points and
obstacles)."""

from __future__ import annotations

import hashlib
import io
import json
import logging
import math
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from trajplan.errors import InputError, RobotError
from trajplan.files import read_bounded
from trajplan.robot.model import MeshCollision, RobotModel
from trajplan.robot.spheres import fit_spheres, overshoot

_LOGGER = logging.getLogger(__name__)

# bytes (10 MB), as a URDF: published collision meshes are 2-200 kB (example-robot-data's Panda: 10-15 kB each); a
# 10 MB binary STL is 200 000 triangles, more than a collision mesh has, and its fit would take minutes.
MAX_MESH_BYTES = 10_000_000
DEFAULT_MESH_SPHERES = 12  # spheres per link: the Panda's links reach 16-43 mm beyond their hulls (docs/robots.md)
MAX_MESH_SPHERES = 64  # per link: every sphere is a primitive of every obstacle and self-collision pair
# Bumped whenever `fit_spheres` changes, so that no cached fit of an older method is read as this one's.
FIT_VERSION = 1
# The cache's folder: $TRAJPLAN_CACHE, else $XDG_CACHE_HOME/trajplan, else ~/.cache/trajplan. A fit belongs to a mesh
# file's bytes, not to a task or a result: every task and result of one robot shares it, `check` (which writes no
# result) fills it, and a result folder, written only once a solve succeeds, could not hold it before the solve.
CACHE_ENV = "TRAJPLAN_CACHE"


@dataclass(frozen=True, eq=False)
class FittedLink:
    """The spheres fitted to one link's collision meshes, in the link's frame: they stand for it as a task's
    ``[[collision.link]]`` spheres do."""

    link: str
    files: tuple[str, ...]  # the mesh files read (resolved paths), one per <collision> <mesh>
    sha256: tuple[str, ...]  # of each file's bytes
    spheres: np.ndarray  # (k, 4): x, y, z in the link's frame and r, m
    overshoot: float  # m: the farthest any sphere reaches beyond its mesh's convex hull


def cache_folder() -> Path:
    """Where fits are cached (`CACHE_ENV`)."""
    given = os.environ.get(CACHE_ENV)
    if given:
        return Path(given)
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "trajplan"


def resolve_mesh(urdf_path: Path, filename: str) -> Path:
    """The file a ``<mesh filename>`` names, found as yourdfpy finds it (`yourdfpy.filename_handler_magic`): relative
    to the URDF's folder, ``package://pkg/…`` relative to the URDF's folder and each folder above it, or as written.
    Where none exists, the first candidate (beside the URDF, the package's name dropped): what the error names."""
    import yourdfpy

    folder = str(Path(urdf_path).parent)
    found = yourdfpy.filename_handler_magic(filename, dir=folder)
    return Path(found if os.path.isfile(found) else yourdfpy.filename_handler_relative(filename, dir=folder))


def fit_link(model: RobotModel, link: str, most: int, cache: Path | None = None) -> FittedLink:
    """Read ``link``'s collision meshes and cover them with spheres: at most ``most`` per link, shared among its
    meshes (`fit_spheres`), each mesh's fit read from the cache where a valid one is there (`cache`: the folder,
    default `cache_folder`).

    Raises
    ------
    RobotError
        Naming the URDF, the link and the file: a mesh file missing, above MAX_MESH_BYTES or unreadable, a mesh with
        no triangle, a ``<mesh scale>`` that is not 1 or 3 finite numbers > 0.
    """
    mine = [mesh for mesh in model.collision.meshes if mesh.link == link]
    assert mine, f"fit_link: {link} has no mesh"
    share = max(1, most // len(mine))
    files, digests, spheres, reach = [], [], [], 0.0
    for mesh in mine:
        path = resolve_mesh(model.path, mesh.filename)
        vertices, faces, digest = _read_mesh(model.path, mesh, path, _scale(model.path, mesh))
        fitted = _cached_fit(cache or cache_folder(), digest, _scale(model.path, mesh), share, vertices, faces)
        reach = max(reach, overshoot(fitted, vertices))
        rotation, offset = mesh.origin[:3, :3], mesh.origin[:3, 3]
        spheres.append(np.column_stack([fitted[:, :3] @ rotation.T + offset, fitted[:, 3]]))
        files.append(str(path))
        digests.append(digest)
    return FittedLink(
        link=link, files=tuple(files), sha256=tuple(digests), spheres=np.concatenate(spheres), overshoot=reach
    )


def _place(mesh: MeshCollision) -> str:
    return f"link '{mesh.link}' <collision> <mesh filename=\"{mesh.filename}\">"


def _scale(urdf_path: Path, mesh: MeshCollision) -> np.ndarray:
    """``<mesh scale>`` as 3 factors (one number scales all three axes, as yourdfpy reads it)."""
    if mesh.scale is None:
        return np.ones(3)
    scale = np.asarray(mesh.scale, dtype=float)
    if scale.size not in (1, 3) or not np.all(np.isfinite(scale) & (scale > 0)):
        raise RobotError(urdf_path, f"link '{mesh.link}' <mesh scale>", "1 or 3 finite numbers > 0", mesh.scale)
    return np.broadcast_to(scale, 3).copy()


def _read_mesh(
    urdf_path: Path, mesh: MeshCollision, path: Path, scale: np.ndarray
) -> tuple[np.ndarray, np.ndarray, str]:
    """The mesh's scaled vertices (m, in its collision frame), its faces and its file's SHA-256."""
    import trimesh

    try:
        data = read_bounded(path, "mesh file", RobotError, MAX_MESH_BYTES)
    except InputError as err:  # name the URDF and the link first: the mesh path alone does not say who wanted it
        raise RobotError(urdf_path, _place(mesh), f"{err.expected}, resolved to {path}", err.got) from err
    kind = path.suffix.lower().lstrip(".")
    try:
        loaded = trimesh.load(io.BytesIO(data), file_type=kind, force="mesh", process=False)
        vertices = np.asarray(loaded.vertices, dtype=float) * scale
        faces = np.asarray(loaded.faces, dtype=np.int64).reshape(-1, 3)
    except Exception as err:  # trimesh raises anything from its readers (ValueError, KeyError, IndexError, …)
        expected = f"a mesh trimesh reads (STL, OBJ, DAE, PLY…) at {path}"
        raise RobotError(urdf_path, _place(mesh), expected, f"{type(err).__name__}: {err}") from err
    if faces.shape[0] == 0 or not np.all(np.isfinite(vertices)) or faces.min() < 0 or faces.max() >= len(vertices):
        raise RobotError(urdf_path, _place(mesh), f"a mesh with triangles and finite vertices at {path}",
                         f"{faces.shape[0]} triangles")  # fmt: skip
    return vertices, faces, hashlib.sha256(data).hexdigest()


def _cache_path(cache: Path, digest: str, scale: np.ndarray, most: int) -> Path:
    key = json.dumps([FIT_VERSION, digest, [float(x) for x in scale], most])
    return cache / "mesh-spheres" / f"{hashlib.sha256(key.encode()).hexdigest()}.json"


def _cached_fit(
    cache: Path, digest: str, scale: np.ndarray, most: int, vertices: np.ndarray, faces: np.ndarray
) -> np.ndarray:
    """The mesh's spheres (its collision frame) from the cache, or fitted and cached.

    An entry is never trusted: it is used only if it parses, names this key, holds 1 to ``most`` finite spheres and
    they hold every vertex (a corrupt, truncated or edited entry is refitted and replaced). Writing is best effort
    (a read-only home only costs the next run the fit) and atomic: a fresh private file renamed into place, so a
    reader never sees half an entry. This is a cache, not a result, and `trajplan.io.atomic` stands above this layer.
    """
    path = _cache_path(cache, digest, scale, most)
    key = {"version": FIT_VERSION, "sha256": digest, "scale": [float(x) for x in scale], "most": most}
    try:
        entry = json.loads(path.read_text(encoding="utf-8"))
        spheres = spheres_from_list(entry["spheres"], most)
        if {k: entry[k] for k in key} == key and _holds(spheres, vertices):
            return spheres
        _LOGGER.warning("%s: a cached fit that does not match its mesh: refitted", path)
    except FileNotFoundError:
        pass
    except (OSError, ValueError, KeyError, TypeError) as err:
        _LOGGER.warning("%s: an unreadable cached fit (%s): refitted", path, err)
    spheres = fit_spheres(vertices, faces, most)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, scratch = tempfile.mkstemp(prefix=".fit-", suffix=".json", dir=path.parent)
        with os.fdopen(fd, "w", encoding="utf-8") as stream:
            json.dump(key | {"spheres": spheres.tolist()}, stream)
        os.replace(scratch, path)
    except OSError as err:
        _LOGGER.info("%s: fit not cached (%s)", path, err)
    return spheres


def _holds(spheres: np.ndarray, vertices: np.ndarray) -> bool:
    """Whether every vertex lies in some sphere."""
    gap = np.linalg.norm(vertices[:, None, :] - spheres[None, :, :3], axis=-1) - spheres[None, :, 3]
    return bool(np.all(gap.min(axis=1) <= 0))


def spheres_from_list(raw: object, most: int) -> np.ndarray:
    """``[[x, y, z, r], …]`` read back: 1 to ``most`` rows of 4 finite numbers, r > 0.

    Raises
    ------
    ValueError
        Anything else.
    """
    if not isinstance(raw, list) or not 1 <= len(raw) <= most:
        raise ValueError(f"expected 1 to {most} spheres, got {type(raw).__name__}")
    rows = [row for row in raw if isinstance(row, list) and len(row) == 4]
    numbers = all(isinstance(x, int | float) and not isinstance(x, bool) for row in rows for x in row)
    if len(rows) != len(raw) or not numbers:
        raise ValueError("expected rows [x, y, z, r] of numbers")
    spheres = np.array(rows, dtype=float)
    if not (np.all(np.isfinite(spheres)) and np.all(spheres[:, 3] > 0)):
        raise ValueError("expected finite spheres with r > 0")
    return spheres


def fits_to_json(fits: tuple[FittedLink, ...]) -> bytes:
    """The fits as the JSON a result stores (``/files/mesh_spheres``), read back by `fits_from_json`."""
    links = [
        {
            "link": fit.link,
            "files": list(fit.files),
            "sha256": list(fit.sha256),
            "spheres": fit.spheres.tolist(),
            "overshoot": fit.overshoot,
        }
        for fit in fits
    ]
    return json.dumps({"version": FIT_VERSION, "links": links}, indent=1).encode("utf-8")


def fits_from_json(data: bytes) -> dict[str, FittedLink]:
    """The fits a result stores, by link.

    Raises
    ------
    ValueError
        Not what `fits_to_json` writes.
    """
    try:
        document = json.loads(data.decode("utf-8"))
        fits = {}
        for entry in document["links"]:
            spheres = spheres_from_list(entry["spheres"], MAX_MESH_SPHERES)
            reach = float(entry["overshoot"])
            if not (isinstance(entry["link"], str) and math.isfinite(reach)):
                raise ValueError("expected a link name and a finite overshoot")
            fits[entry["link"]] = FittedLink(
                link=entry["link"],
                files=tuple(str(f) for f in entry["files"]),
                sha256=tuple(str(s) for s in entry["sha256"]),
                spheres=spheres,
                overshoot=reach,
            )
    except (UnicodeDecodeError, KeyError, TypeError, AttributeError) as err:
        raise ValueError(f"expected trajplan's fitted spheres, got {type(err).__name__}: {err}") from err
    return fits
