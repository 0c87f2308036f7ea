"""File helpers shared by every verb: atomic writes, hashes, manifests and the shipped data folder."""

from __future__ import annotations

import contextlib
import hashlib
import json
import math
import numbers
import os
import platform
import sys
import tempfile
from collections.abc import Iterator, Mapping
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from efclab.errors import InputError


def data_directory() -> Path:
    """The folder of shipped data and parameter files (``data/`` of the repository).

    ``EFCLAB_DATA`` overrides it, for a user who keeps the files elsewhere.
    """
    override = os.environ.get("EFCLAB_DATA")
    folder = Path(override) if override else Path(__file__).resolve().parents[1] / "data"
    if not folder.is_dir():
        raise InputError(
            f"{folder}: shipped data folder not found (install with 'pip install -e .' or set EFCLAB_DATA)"
        )
    return folder


def data_file(*parts: str) -> Path:
    """A file of the shipped data folder, e.g. ``data_file("vehicle", "half_vehicle.toml")``."""
    path = data_directory().joinpath(*parts)
    if not path.exists():
        raise InputError(f"{path}: shipped data file not found")
    return path


@contextlib.contextmanager
def atomic_path(destination: str | os.PathLike[str]) -> Iterator[Path]:
    """Yield a temporary path beside ``destination``; rename it onto ``destination`` only on success.

    A failed or interrupted write never leaves a half-written file behind.
    """
    destination = Path(destination)
    destination.parent.mkdir(parents=True, exist_ok=True)
    handle, temporary_name = tempfile.mkstemp(prefix=f".{destination.name}.", suffix=".tmp", dir=destination.parent)
    os.close(handle)
    temporary = Path(temporary_name)
    # mkstemp creates the file 0600; give the result the permissions of any file the user creates.
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(temporary, 0o666 & ~umask)
    try:
        yield temporary
        os.replace(temporary, destination)
    finally:
        if temporary.exists():
            temporary.unlink()


def write_text_atomic(destination: str | os.PathLike[str], text: str) -> None:
    with atomic_path(destination) as temporary:
        temporary.write_text(text, encoding="utf-8")


def write_json_atomic(destination: str | os.PathLike[str], payload: Any) -> None:
    write_text_atomic(destination, json.dumps(payload, indent=2, sort_keys=False) + "\n")


def parse_number(text: Any, where: Any, row: int, column: str, allow_empty: bool = False) -> float:
    """A number of a table cell, or InputError naming the file, the row (as a spreadsheet counts: header = 1) and
    the column: ``"FILE: row 5, column force_N: 'abc' is not a number"``, ``"...: nan is not a finite number"``.

    The one number parser of efclab's readers (measurements, source files, track CSVs, results folders).
    ``allow_empty``: an empty cell (or "nan") is NaN ("not applicable", docs/results.md) instead of an error.
    """
    raw = str(text).strip()
    if allow_empty and raw.lower() in ("", "nan"):
        return math.nan
    try:
        value = float(raw)
    except ValueError:
        raise InputError(f"{where}: row {row}, column {column}: {raw!r} is not a number") from None
    if not math.isfinite(value):
        raise InputError(f"{where}: row {row}, column {column}: {raw} is not a finite number")
    return value


# The one float format of every CSV efclab writes: ten significant digits (1e-10 relative, far below any
# measurement or index tolerance), an empty cell for NaN ("not applicable", docs/results.md).
CSV_FLOAT_FORMAT = "%.10g"


def write_csv_atomic(destination: str | os.PathLike[str], frame: Any, index: bool = False) -> None:
    """A pandas DataFrame to CSV atomically, in efclab's one float format (NaN as an empty cell)."""
    with atomic_path(destination) as temporary:
        frame.to_csv(temporary, index=index, na_rep="", float_format=CSV_FLOAT_FORMAT)


def read_text_file(path: str | os.PathLike[str], what: str = "file") -> str:
    """The text of a UTF-8 file (a leading byte-order mark dropped), or an InputError of one line naming it.

    Refused: a missing file, a folder, an unreadable file, a UTF-16/UTF-32 file, a binary file (NUL bytes) and
    bytes that are not UTF-8. Every reader of the user's text files (CSV, TOML, JSON) goes through here, so that
    all of them accept and refuse the same files. ``what`` names the file's role in the messages, e.g. "track file".
    """
    path = Path(path)
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise InputError(f"{path}: {what} not found") from None
    except IsADirectoryError:
        raise InputError(f"{path}: is a folder, expected a {what}") from None
    except OSError as error:
        raise InputError(f"{path}: {what} cannot be read ({error.strerror or error})") from None
    for mark, encoding in _UNICODE_MARKS:
        if data.startswith(mark):
            raise InputError(f"{path}: {what} is {encoding} text; save it as UTF-8")
    if b"\x00" in data:
        raise InputError(f"{path}: {what} is a binary file, not text (NUL byte at offset {data.index(0)})")
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as error:
        raise InputError(
            f"{path}: {what} is not UTF-8 text (byte 0x{data[error.start]:02x} at offset {error.start})"
        ) from None


# Byte-order marks of the encodings a user's editor may save in (UTF-32 before UTF-16: its mark starts alike).
_UNICODE_MARKS = (
    (b"\xff\xfe\x00\x00", "UTF-32"),
    (b"\x00\x00\xfe\xff", "UTF-32"),
    (b"\xff\xfe", "UTF-16"),
    (b"\xfe\xff", "UTF-16"),
)


def read_toml_file(path: str | os.PathLike[str], what: str = "TOML file") -> dict[str, Any]:
    """Parse a TOML file read by :func:`read_text_file`; a malformed file is an InputError naming it."""
    import tomllib

    text = read_text_file(path, what)
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as error:
        raise InputError(f"{path}: not valid TOML ({error})") from None


def read_json_file(path: str | os.PathLike[str], what: str) -> Any:
    """Parse a JSON file; a missing or malformed file is an InputError naming it (``what``: e.g. "grid result")."""
    text = read_text_file(path, what)
    try:
        return json.loads(text)
    except json.JSONDecodeError as error:
        raise InputError(f"{path}: not valid JSON (line {error.lineno}, column {error.colno}): {error.msg}") from None
    except RecursionError:
        raise InputError(f"{path}: not valid JSON (nested too deeply)") from None


def json_safe(value: Any) -> Any:
    """``value`` with every non-finite float (NaN, inf, also numpy's) replaced by None: JSON has no NaN.

    Callers say in the payload why a value is null (e.g. a fit % of a test whose force does not vary).
    """
    if isinstance(value, Mapping):
        return {key: json_safe(item) for key, item in value.items()}
    if isinstance(value, list | tuple):
        return [json_safe(item) for item in value]
    if isinstance(value, bool | str) or value is None:
        return value
    if hasattr(value, "tolist"):  # numpy scalars and arrays
        return json_safe(value.tolist())
    if isinstance(value, numbers.Integral):
        return int(value)
    if isinstance(value, numbers.Real):
        return float(value) if math.isfinite(value) else None
    return value


def json_text(payload: Any, indent: int | None = None) -> str:
    """Standard JSON of ``payload`` (non-finite numbers as null, see :func:`json_safe`); never NaN or Infinity."""
    return json.dumps(json_safe(payload), indent=indent, allow_nan=False)


def check_output_file(
    path: str | os.PathLike[str], option: str = "--out", suffixes: tuple[str, ...] | None = None
) -> Path:
    """Refuse, before any work, an output file that could not be written; returns it as a Path.

    Refused with an InputError: a path that is a folder, a path under a file, a folder that cannot be written
    (read-only, immutable or a read-only file system: tried by creating and removing a temporary file there, so
    it also holds for root) and, when ``suffixes`` are given, another file extension. Missing folders are fine
    (the writer creates them).
    """
    path = Path(path)
    if path.is_dir():
        raise InputError(f"{option} {path}: is a folder, expected a file name")
    if suffixes is not None and path.suffix.lower() not in suffixes:
        raise InputError(f"{option} {path}: unsupported file extension {path.suffix!r} (use {', '.join(suffixes)})")
    _check_writable_folder(path.parent, option, path)
    return path


def check_output_folder(path: str | os.PathLike[str], option: str = "--out") -> Path:
    """Refuse, before any work, an output folder that is a file, lies under a file or cannot be written."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise InputError(f"{option} {path}: exists and is not a folder")
    _check_writable_folder(path, option, path)
    return path


def plot_suffixes() -> tuple[str, ...]:
    """The file extensions matplotlib can save a figure as (``.png``, ``.pdf``, ``.svg``, ...)."""
    from matplotlib.backend_bases import FigureCanvasBase

    return tuple(sorted(f".{name}" for name in FigureCanvasBase.get_supported_filetypes()))


def check_plot_file(path: str | os.PathLike[str] | None, option: str = "--plot") -> Path | None:
    """:func:`check_output_file` for a figure: the extension must be one matplotlib writes. None passes."""
    if path is None:
        return None
    return check_output_file(path, option, plot_suffixes())


def _check_writable_folder(folder: Path, option: str, target: Path) -> None:
    existing = folder
    while not existing.exists():
        if existing.parent == existing:
            break
        existing = existing.parent
    if existing.exists() and not existing.is_dir():
        raise InputError(f"{option} {target}: {existing} is a file, not a folder")
    try:
        handle, probe = tempfile.mkstemp(prefix=".efclab-write-check.", dir=existing)
    except OSError as error:
        raise InputError(f"{option} {target}: cannot write in {existing} ({error.strerror or error})") from None
    os.close(handle)
    os.unlink(probe)


def sha256_of_file(path: str | os.PathLike[str]) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as stream:
        for block in iter(lambda: stream.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def package_versions() -> dict[str, str]:
    """Versions of Python and of the libraries a result depends on."""
    from importlib import metadata

    versions = {"python": platform.python_version(), "platform": platform.platform()}
    for name in ("efclab", "casadi", "numpy", "scipy", "pandas", "matplotlib", "cma", "dask", "distributed"):
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = "not installed"
    return versions


def manifest(
    command: str,
    settings: Mapping[str, Any],
    input_files: list[str | os.PathLike[str]] = (),  # type: ignore[assignment]
    seed: int | None = None,
) -> dict[str, Any]:
    """What a run needs to be reproduced: command, settings, seed, versions and input-file hashes."""
    return {
        "command": command,
        "argv": sys.argv,
        "created_utc": datetime.now(UTC).isoformat(timespec="seconds"),
        "settings": dict(settings),
        "seed": seed,
        "versions": package_versions(),
        "inputs": [{"file": str(path), "sha256": sha256_of_file(path)} for path in input_files],
    }


# --- the results folder's manifest contract (docs/results.md, "The manifest") ------------------------------


def folder_state(directory: str | os.PathLike[str], exclude: tuple[str, ...] = ()) -> dict[str, tuple[int, int, int]]:
    """(modification time ns, inode, size) of every file under ``directory`` by POSIX path relative to it; hidden
    files (the temporary files of :func:`atomic_path`) and the ``exclude`` paths left out. Two states differ for a
    file rewritten even with the same bytes (atomic writes make a new inode), without reading any file."""
    directory = Path(directory)
    state = {}
    for path in sorted(directory.rglob("*")):
        parts = path.relative_to(directory).parts
        relative = "/".join(parts)
        if path.is_file() and not any(part.startswith(".") for part in parts) and relative not in exclude:
            status = path.stat()
            state[relative] = (status.st_mtime_ns, status.st_ino, status.st_size)
    return state


def verify_manifest_files(
    directory: str | os.PathLike[str], manifest_payload: Mapping[str, Any] | None, manifest_name: str = "manifest.json"
) -> frozenset[Path] | None:
    """The files a results folder's manifest vouches for, each checked against its recorded sha256.

    Returns the listed files (resolved paths), or None when the manifest lists none (no manifest, or a folder put
    together by single verbs: then every file present counts). A listed file that is missing or whose content
    changed since the run wrote it is an InputError naming the file: the report must not draw a folder whose files
    disagree with its manifest.
    """
    if not manifest_payload or "files" not in manifest_payload:
        return None
    directory = Path(directory)
    files = manifest_payload["files"]
    if not isinstance(files, Mapping):
        raise InputError(f"{directory / manifest_name}: 'files' must map file names to sha256")
    listed = set()
    for relative, digest in files.items():
        path = directory / str(relative)
        if not path.is_file():
            raise InputError(f"{path}: listed in {directory / manifest_name} but missing")
        if sha256_of_file(path) != digest:
            raise InputError(
                f"{path}: changed since the run wrote it (its sha256 differs from {directory / manifest_name}); "
                "rerun it with efclab run, or remove the manifest to report the folder as it is"
            )
        listed.add(path.resolve())
    return frozenset(listed)
