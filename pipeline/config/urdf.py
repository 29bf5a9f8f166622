"""URDF files of spatial arms: a robot of the ``example-robot-data`` package by name, or a
path to a ``.urdf`` file.

``example-robot-data`` ships URDF files only (no Python loader in its wheel): its files are
found through the installed distribution's file list (``importlib.metadata``), never through
a path of this machine. A name maps to one file of the package (:data:`ROBOT_FILES`, paths
below its ``robots/`` folder). Meshes are not read (the mechanics needs the kinematic and
inertial data only).

A dataset holds the text of every URDF its cases give by path (keyed by its sha256,
:data:`pipeline.storage.schema.META_URDFS`): :func:`stored_urdf` takes a case's URDF from
there, checking the key; named robots are read from the installed package again.
"""
from __future__ import annotations

import difflib
import functools
import hashlib
from collections.abc import Mapping
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path, PurePosixPath

from pipeline.errors import UrdfError

#: the distribution that ships the named robots
DISTRIBUTION = "example-robot-data"
#: the folder of the distribution's files that holds the robots (a path suffix)
ROBOTS_DIR = PurePosixPath("share/example-robot-data/robots")
#: robot name -> its URDF file below :data:`ROBOTS_DIR`
ROBOT_FILES = {
    "panda": "panda_description/urdf/panda.urdf",
    "ur3": "ur_description/urdf/ur3_robot.urdf",
    "ur5": "ur_description/urdf/ur5_robot.urdf",
    "ur10": "ur_description/urdf/ur10_robot.urdf",
    "kinova": "kinova_description/robots/kinova.urdf",
    "xarm7": "xarm_description/urdf/xarm7.urdf",
    "z1": "z1_description/urdf/z1.urdf",
}
#: the robots that can be given by name (``urdf: panda``)
ROBOT_NAMES: tuple[str, ...] = tuple(ROBOT_FILES)


@dataclass(frozen=True)
class UrdfSource:
    """A resolved URDF: the reference as the user wrote it, the file's text and its sha256
    (hex). The case id uses ``ref`` and ``sha256``, never a machine path."""

    ref: str
    xml: str
    sha256: str


def is_robot_name(ref: str) -> bool:
    """Whether ``ref`` names a robot of :data:`ROBOT_NAMES` (else it is a file path)."""
    return ref in ROBOT_FILES


def text_sha256(text: str) -> str:
    """sha256 (hex) of the UTF-8 bytes of a URDF text: the file's sha256 when ``text`` is
    the file decoded as UTF-8 (:func:`resolve_urdf`)."""
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def stored_urdf(ref: str, sha256: str, texts: Mapping[str, str]) -> UrdfSource | None:
    """The URDF ``ref`` of sha256 ``sha256`` from ``texts`` (sha256 -> text, a dataset's
    :data:`~pipeline.storage.schema.META_URDFS`), None if ``texts`` has no such key.

    Raises UrdfError if the stored text's sha256 is not its key (a damaged dataset)."""
    text = texts.get(sha256) if isinstance(sha256, str) else None
    if text is None:
        return None
    actual = text_sha256(text)
    if actual != sha256:
        raise UrdfError(f"the dataset's stored text of {ref!r} (sha256 {sha256}) has sha256 "
                        f"{actual}: the dataset is damaged")
    return UrdfSource(ref=ref, xml=text, sha256=sha256)


def changed_problem(ref: str, *, recorded: str, found: str) -> str:
    """Why the URDF ``ref`` (sha256 ``found`` now) is not the one a case recorded
    (``recorded``): a named robot of another installed package version, or a changed file."""
    if is_robot_name(ref):
        return (f"got {recorded}, but the installed {DISTRIBUTION} "
                f"{metadata.version(DISTRIBUTION)} has a {ref!r} URDF of sha256 {found}: the "
                f"installed {DISTRIBUTION} differs from the one this case was computed with "
                f"(a dataset records that version in its provenance, "
                f"pipeline.library_versions)")
    return (f"got {recorded} but the file {ref!r} has sha256 {found}: it changed since this "
            f"case was written")


def _choices_hint(ref: str) -> str:
    """The valid names and, for a near miss, a did-you-mean."""
    text = "valid robot names: " + ", ".join(ROBOT_NAMES)
    stem = PurePosixPath(ref).stem.lower() if ref else ""     # 'UR5.urdf' -> 'ur5'
    near = [n for n in ROBOT_NAMES if n == stem] or \
        difflib.get_close_matches(stem, ROBOT_NAMES, n=1)
    if near:
        text += f" (did you mean '{near[0]}'?)"
    return text + "; or a path to a .urdf file (relative to the config file's folder)"


@functools.cache
def _package_files() -> dict[str, Path]:
    """Every file of the installed distribution below :data:`ROBOTS_DIR`, by its path
    relative to that folder (posix), located on disk."""
    try:
        dist = metadata.distribution(DISTRIBUTION)
    except metadata.PackageNotFoundError:
        raise UrdfError(f"robots by name need the package {DISTRIBUTION}, which is not "
                        f"installed (pip install {DISTRIBUTION}); or give a path to a "
                        f".urdf file") from None
    out = {}
    depth = len(ROBOTS_DIR.parts)
    for f in dist.files or ():
        parts = PurePosixPath(str(f)).parts
        for i in range(len(parts) - depth):
            if parts[i:i + depth] == ROBOTS_DIR.parts:
                out[str(PurePosixPath(*parts[i + depth:]))] = Path(str(dist.locate_file(f)))
                break
    return out


def robot_path(name: str) -> Path:
    """The installed URDF file of the robot ``name`` (one of :data:`ROBOT_NAMES`).

    Raises UrdfError for an unknown name (listing the valid ones) or a package that lacks
    the file."""
    if name not in ROBOT_FILES:
        raise UrdfError(f"unknown robot {name!r}; {_choices_hint(name)}")
    path = _package_files().get(ROBOT_FILES[name])
    if path is None or not path.is_file():
        raise UrdfError(f"robot {name!r}: the installed {DISTRIBUTION} "
                        f"{metadata.version(DISTRIBUTION)} has no file "
                        f"{ROBOTS_DIR / ROBOT_FILES[name]}")
    return path


@functools.lru_cache(maxsize=64)
def _read(path: Path, mtime_ns: int, size: int) -> tuple[str, str]:
    """``(text, sha256)`` of a file (cached on its path, modification time and size)."""
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise UrdfError(f"{path}: cannot read the URDF file: {exc.strerror or exc}") from None
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise UrdfError(f"{path}: the URDF file is not UTF-8 text ({exc})") from None
    return text, hashlib.sha256(data).hexdigest()


def resolve_urdf(ref: str, *, base_dir: Path | None = None) -> UrdfSource:
    """The URDF that ``ref`` names: a robot of :data:`ROBOT_NAMES`, else a file path,
    relative to ``base_dir`` (the config file's folder; default the working directory).

    Raises UrdfError (an InputError) when ``ref`` is not a string, names no robot and no
    file (the message lists :data:`ROBOT_NAMES`, with a did-you-mean), or cannot be read."""
    if not isinstance(ref, str) or not ref.strip():
        raise UrdfError(f"got {ref!r}; expected a robot name or a .urdf path; "
                        f"{_choices_hint('')}")
    if is_robot_name(ref):
        path = robot_path(ref)
    else:
        try:    # ~user of no user, a name too long: the path cannot be looked up
            path = Path(ref).expanduser()
            if not path.is_absolute() and base_dir is not None:
                path = Path(base_dir) / path
            is_file, exists = path.is_file(), path.exists()
        except (OSError, RuntimeError) as exc:
            cause = getattr(exc, "strerror", None) or str(exc)
            raise UrdfError(f"{ref[:80]}{'...' if len(ref) > 80 else ''}: cannot look up the "
                            f"URDF path: {cause}; expected a path to a .urdf file (relative "
                            f"to the config file's folder) or a robot name") from None
        if not is_file:
            what = "no such file" if not exists else "not a file"
            looks_like_name = "/" not in ref and not ref.endswith(".urdf")
            problem = f"unknown robot {ref!r}" if looks_like_name else f"{path}: {what}"
            raise UrdfError(f"{problem}; {_choices_hint(ref)}")
    stat = path.stat()
    text, sha = _read(path.resolve(), stat.st_mtime_ns, stat.st_size)
    return UrdfSource(ref=ref, xml=text, sha256=sha)
