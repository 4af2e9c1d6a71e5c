"""Files as every stage writes them: atomic files, atomic directories (manifest last), SHA-256 and JSON.

This module imports nothing of the project; every stage imports it. Decisions:

- **A file** is written to a temporary sibling ``.NAME.tmp-PID-XXXXXXXX`` (plus ``NAME``'s suffix; the same directory, so that the
  rename is atomic on POSIX), flushed and fsync'd, given the user's mode ``0o666 & ~umask`` (:func:`file_mode`;
  a writer may have made it 0600), then renamed over ``NAME`` (``os.replace``). A failure at
  any point removes the temporary and leaves the previous ``NAME`` as it was.
- **A directory** is built in a temporary sibling ``.NAME.tmp-PID-XXXXXXXX``; every file in it gets the
  same mode and is fsync'd, its manifest is written last (its presence marks a complete directory) and the
  directory is then swapped into place: on Linux by exchanging the two paths atomically (``renameat2(RENAME_EXCHANGE)``, through
  ``ctypes``: Python has no binding), elsewhere, or where the filesystem refuses, by two renames (the
  previous directory is moved to ``.NAME.old-PID-XXXXXXXX`` and the new one renamed to ``NAME``). ``NAME``
  is therefore always either the complete previous directory or the complete new one, never a half; in the
  two-rename fallback it is absent for the instant between the renames. The previous directory is deleted.
- **Leftovers** of a writer killed mid-way carry its process id: :func:`remove_stale_temporaries` deletes
  only names of exactly that pattern whose process is no longer alive (never a live writer's, never
  anything else).
- **JSON**: :func:`dumps_json` is the encoding of every JSON file (indent 2, sorted keys, a final newline);
  :func:`canonical_json` the encoding configurations are hashed in (sorted keys, no whitespace), and
  :func:`config_hash` its SHA-256. Both convert numpy scalars and arrays, paths, mappings, sets and tuples
  with :func:`json_default`. The canonical form names the cache folders of pipeline stages: changing it
  changes every stage key, so it needs a new ``mmots.pipeline.scheduler.STAGE_KEY_VERSION``
  (``tests/test_configs.py`` checks the committed run's keys at its version).
"""

from __future__ import annotations

import contextlib
import ctypes
import errno
import functools
import hashlib
import json
import os
import re
import secrets
import shutil
import sys
from collections.abc import Callable, Iterable, Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ParamSpec, TypeVar

_P = ParamSpec("_P")
_R = TypeVar("_R")

#: the file name of a directory's manifest, written last
MANIFEST = "manifest.json"
_TEMP_KINDS = ("tmp", "old")


# ------------------------------------------------------------------------------------------------ JSON
def json_default(o: Any) -> Any:
    """``json.dumps``' ``default``: paths as strings, mappings as dicts, sets/tuples as lists, numpy via ``tolist``."""
    if isinstance(o, Path):
        return str(o)
    if isinstance(o, Mapping):
        return dict(o)
    if isinstance(o, (set, frozenset, tuple)):
        return list(o)
    if hasattr(o, "tolist"):  # numpy scalars and arrays
        return o.tolist()
    raise TypeError(f"not JSON serialisable: {o!r}")


def dumps_json(obj: Any, *, allow_nan: bool = True) -> str:
    """The text of a JSON file: indented by 2, keys sorted, a final newline.

    ``allow_nan=False`` raises ``ValueError`` on NaN/inf (which strict JSON readers reject).
    """
    return json.dumps(obj, indent=2, sort_keys=True, default=json_default, allow_nan=allow_nan) + "\n"


def canonical_json(obj: Any) -> str:
    """The canonical text of a configuration (key order does not matter): what :func:`config_hash` hashes."""
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), default=json_default)


def config_hash(obj: Any, length: int = 12) -> str:
    """A stable hex digest (the first ``length`` hex digits of a SHA-256) of a JSON-serialisable configuration."""
    return hashlib.sha256(canonical_json(obj).encode("utf-8")).hexdigest()[:length]


# ------------------------------------------------------------------------------------------------ SHA-256
def bytes_sha256(data: bytes) -> str:
    """Hex SHA-256 of ``data``."""
    return hashlib.sha256(data).hexdigest()


def file_sha256(path: str | os.PathLike[str], chunk_bytes: int = 1 << 20) -> str:
    """Hex SHA-256 of a file's bytes, read in ``chunk_bytes`` pieces."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        while chunk := f.read(chunk_bytes):
            h.update(chunk)
    return h.hexdigest()


def bad_listed_file(root: str | os.PathLike[str], files: dict[str, str]) -> tuple[str, str] | None:
    """The first ``(name, "missing" | "corrupt")`` of the files a manifest lists as ``{name: sha256}`` under
    ``root``, or ``None`` when every one is there with its hash (each loader words its own error)."""
    for name, digest in files.items():
        fp = Path(root) / name
        if not fp.is_file():
            return name, "missing"
        if file_sha256(fp) != digest:
            return name, "corrupt"
    return None


def tree_sha256(root: str | os.PathLike[str], exclude: Iterable[str] = ()) -> dict[str, str]:
    """``{relative posix path: sha256}`` of every regular file under ``root`` (sorted; ``exclude``: names of
    files or folders, at any depth, left out).

    A file ``root`` gives ``{its name: sha256}``; ``__pycache__`` folders are skipped.
    """
    root = Path(root)
    skip = {*exclude, "__pycache__"}
    if root.is_file():
        return {root.name: file_sha256(root)}
    out: dict[str, str] = {}
    for p in sorted(root.rglob("*")):
        rel = p.relative_to(root)
        if p.is_file() and not skip.intersection(rel.parts):
            out[rel.as_posix()] = file_sha256(p)
    return out


# ------------------------------------------------------------------------------------------------ what a directory is
def describe_dir(path: str | os.PathLike[str]) -> str:
    """A phrase for error messages saying what ``path`` is, from its manifest's ``kind`` or ``format``.

    ``"a 'mmots.train-sac' directory"``, ``"a 'mmots-dataset' directory"``, ``"a directory with no mmots
    manifest"``, ``"not a directory"`` or ``"missing"``: so that a loader pointed at the wrong kind of
    directory can say what it found as well as what it expected. Reads only ``manifest.json`` (JSON).
    """
    p = Path(path)
    if not p.exists():
        return "missing"
    if not p.is_dir():
        return "not a directory"
    try:
        manifest = json.loads((p / MANIFEST).read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError):
        return "a directory with no mmots manifest"
    kind = manifest.get("kind") or manifest.get("format") if isinstance(manifest, dict) else None
    return f"a {kind!r} directory" if isinstance(kind, str) else "a directory with no mmots manifest"


# ------------------------------------------------------------------------------------------------ temporaries
def pid_alive(pid: int) -> bool:
    """Whether a process with this id exists (tells a killed writer's leftovers from a live one's)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def temp_sibling(path: str | os.PathLike[str], kind: str = "tmp") -> Path:
    """A fresh name ``.NAME.<kind>-PID-XXXXXXXX<suffix>`` beside ``path``; nothing is created.

    ``kind`` is ``tmp`` (being written) or ``old`` (being replaced). The name ends with ``path``'s suffix,
    so writers that infer a format from it (``savefig``) write the right one.
    """
    if kind not in _TEMP_KINDS:
        raise ValueError(f"kind: expected one of {_TEMP_KINDS}, got {kind!r}")
    path = Path(path)
    return path.with_name(f".{path.name}.{kind}-{os.getpid()}-{secrets.token_hex(4)}{path.suffix}")


def _temp_pattern(path: Path) -> re.Pattern[str]:
    kinds = "|".join(_TEMP_KINDS)
    return re.compile(rf"^\.{re.escape(path.name)}\.(?:{kinds})-(\d+)-[0-9a-f]{{8}}{re.escape(path.suffix)}$")


def remove_stale_temporaries(path: str | os.PathLike[str]) -> list[Path]:
    """Delete the temporaries of ``path`` (:func:`temp_sibling` names) left by writers that have died.

    Only names of exactly that pattern are touched, and only when their process id is neither this
    process nor a live one. Returns what was deleted.
    """
    path = Path(path)
    if not path.parent.is_dir():
        return []
    pattern = _temp_pattern(path)
    removed = []
    for p in sorted(path.parent.iterdir()):
        m = pattern.match(p.name)
        if m is None:
            continue
        pid = int(m.group(1))
        if pid == os.getpid() or pid_alive(pid):
            continue
        if p.is_dir() and not p.is_symlink():
            shutil.rmtree(p, ignore_errors=True)
        else:
            p.unlink(missing_ok=True)
        removed.append(p)
    return removed


def remove_dead_temporaries(directory: str | os.PathLike[str]) -> list[Path]:
    """:func:`remove_stale_temporaries` for every name in ``directory``: its :func:`temp_sibling` entries
    (``.NAME.tmp-PID-XXXXXXXX<suffix of NAME>``) whose writer has died, e.g. the checkpoint directories of
    a killed run, which a new writer of another name would never clean. Returns what was deleted."""
    directory = Path(directory)
    if not directory.is_dir():
        return []
    kinds = "|".join(_TEMP_KINDS)
    pattern = re.compile(rf"^\.(.+)\.(?:{kinds})-(\d+)-[0-9a-f]{{8}}(\.[^.]*)?$")
    removed = []
    for p in sorted(directory.iterdir()):
        m = pattern.match(p.name)
        if m is None or (m.group(3) or "") != Path(m.group(1)).suffix:
            continue
        pid = int(m.group(2))
        if pid == os.getpid() or pid_alive(pid):
            continue
        _remove(p)
        removed.append(p)
    return removed


# ------------------------------------------------------------------------------------------------ files
def _fsync_dir(path: Path) -> None:
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass  # some filesystems refuse fsync on directories; the rename is still atomic
    finally:
        os.close(fd)


def _fsync_tree(root: Path) -> None:
    for p in sorted(root.rglob("*")):
        if p.is_file() and not p.is_symlink():
            fd = os.open(p, os.O_RDONLY)
            try:
                os.fsync(fd)
            finally:
                os.close(fd)
    for d in sorted((p for p in root.rglob("*") if p.is_dir()), reverse=True):
        _fsync_dir(d)
    _fsync_dir(root)


@functools.cache
def file_mode() -> int:
    """The mode of every file this module commits: ``0o666 & ~umask``, as ``open()`` would create it.

    Writers that ``atomic_file`` hands a name to may create it more restrictively (``tempfile.mkstemp``
    uses 0600), so the mode is set explicitly before the rename. The umask is read once, from
    ``/proc/self/status`` where Linux gives it; elsewhere by the ``os.umask`` set-and-restore, which is
    process-wide and so could race with a thread creating files: done once, it races at most once.
    """
    umask: int | None = None
    with contextlib.suppress(OSError, ValueError):
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("Umask:"):
                umask = int(line.split()[1], 8)
    if umask is None:
        umask = os.umask(0o022)
        os.umask(umask)
    return 0o666 & ~umask


@contextlib.contextmanager
def atomic_file(path: str | os.PathLike[str]) -> Iterator[Path]:
    """Yield a temporary sibling of ``path`` to write; on success it is fsync'd and renamed over ``path``.

    For writers that want a file name (``fig.savefig(tmp)``, ``np.savez(tmp, ...)``). On an exception the
    temporary is removed and ``path`` is left as it was. The parent directory is created if missing.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = temp_sibling(path)
    try:
        yield tmp
        fd = os.open(tmp, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
        os.chmod(tmp, file_mode())  # whatever the writer created it with (mkstemp: 0600)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def atomic_write_bytes(path: str | os.PathLike[str], data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically (temporary sibling, fsync, rename); returns ``path``."""
    path = Path(path)
    with atomic_file(path) as tmp, open(tmp, "wb") as f:
        f.write(data)
        f.flush()
    return path


def atomic_write_text(path: str | os.PathLike[str], text: str) -> Path:
    """:func:`atomic_write_bytes` of UTF-8 text."""
    return atomic_write_bytes(path, text.encode("utf-8"))


def atomic_write_json(path: str | os.PathLike[str], obj: Any, *, allow_nan: bool = True) -> Path:
    """:func:`atomic_write_text` of :func:`dumps_json` ``(obj)``."""
    return atomic_write_text(path, dumps_json(obj, allow_nan=allow_nan))


# ------------------------------------------------------------------------------------------------ directories
def _exchange(a: Path, b: Path) -> bool:
    """Atomically swap two paths with Linux ``renameat2(RENAME_EXCHANGE)``; False where unsupported."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        fn = libc.renameat2
    except (OSError, AttributeError):
        return False
    at_fdcwd, rename_exchange = -100, 2
    fn.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    if fn(at_fdcwd, os.fsencode(a), at_fdcwd, os.fsencode(b), rename_exchange) == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.ENOSYS, errno.EINVAL, errno.EOPNOTSUPP):
        return False
    raise OSError(err, f"renameat2 exchange of {a} and {b} failed: {os.strerror(err)}")


def replace_dir(src: str | os.PathLike[str], dst: str | os.PathLike[str]) -> Path:
    """Move the finished directory ``src`` to ``dst`` (a sibling), replacing whatever ``dst`` was; returns ``dst``.

    ``dst`` is at every instant either what it was or ``src``'s content (see the module docstring).
    """
    src, dst = Path(src), Path(dst)
    if not dst.exists() and not dst.is_symlink():
        os.rename(src, dst)
    elif _exchange(src, dst):
        _remove(src)  # now the previous dst
    else:
        old = temp_sibling(dst, "old")
        os.rename(dst, old)
        os.rename(src, dst)
        _remove(old)
    _fsync_dir(dst.parent)
    return dst


def _remove(p: Path) -> None:
    if p.is_dir() and not p.is_symlink():
        shutil.rmtree(p, ignore_errors=True)
    else:
        p.unlink(missing_ok=True)


@dataclass
class StagedDir:
    """The directory being built by :func:`atomic_dir`: write files under ``path``, then set ``manifest``."""

    path: Path
    """the temporary sibling to write into"""
    manifest: Mapping[str, Any] | None = None
    """written as ``MANIFEST_NAME`` last, when the ``with`` block ends; ``None`` aborts the directory"""


@contextlib.contextmanager
def atomic_dir(
    path: str | os.PathLike[str],
    *,
    manifest_name: str = MANIFEST,
    allow_nan: bool = True,
    owner: str | None = None,
) -> Iterator[StagedDir]:
    """Build a directory that appears at ``path`` complete or not at all, its manifest written last.

    ``with atomic_dir(out) as d:`` write files under ``d.path``, then set ``d.manifest``. When the block
    ends, every file is fsync'd, ``d.manifest`` is written as ``manifest_name`` and the directory replaces
    ``path`` (:func:`replace_dir`). An exception in the block, or a block that sets no manifest
    (``ValueError``), leaves ``path`` as it was and deletes the temporary. Temporaries left by dead
    writers of ``path`` are removed first. The caller decides whether ``path`` may be replaced
    (:func:`claim_replaced_dir`). ``owner`` (a kind, ``"mmots.train-dt"``) also writes the directory's
    ownership record (:data:`OUTPUT_MARKER`, listing every top-level entry), just before the manifest, so that
    a later ``--overwrite`` can prove the directory holds only what mmots wrote.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    remove_stale_temporaries(path)
    staged = StagedDir(temp_sibling(path))
    staged.path.mkdir()
    try:
        yield staged
        if staged.manifest is None:
            raise ValueError(f"atomic_dir: no manifest was set for {str(path)!r}; nothing was committed")
        for p in staged.path.rglob("*"):  # the user's mode, whichever library wrote the file
            if p.is_file() and not p.is_symlink():
                os.chmod(p, file_mode())
        _fsync_tree(staged.path)
        if owner is not None:
            names = {p.name for p in staged.path.iterdir()} | {manifest_name, OUTPUT_MARKER}
            atomic_write_json(staged.path / OUTPUT_MARKER, {"kind": owner, "entries": sorted(names)})
        atomic_write_json(staged.path / manifest_name, staged.manifest, allow_nan=allow_nan)
        _fsync_dir(staged.path)
        replace_dir(staged.path, path)
    finally:
        if staged.path.exists():
            shutil.rmtree(staged.path, ignore_errors=True)


# ------------------------------------------------------------------------------------------------ output dirs
#: the ownership record of an output directory, ``{"kind": "mmots.<command>", "entries": [names]}``: written
#: before anything else goes in, it lists the top-level names mmots writes there; only those are ever removed
OUTPUT_MARKER = ".mmots-output.json"
#: the lock file inside an output directory (and ``.NAME.mmots-lock`` beside a directory replaced whole)
OUTPUT_LOCK = ".mmots-output.lock"
#: the marker file inside a scratch directory (:func:`scratch_dir`): only directories holding it are removed
SCRATCH_MARKER = ".mmots-scratch.json"

_HELD: dict[str, int] = {}  # lock file -> the open descriptor holding its flock, for this process's life


def read_output_record(path: str | os.PathLike[str]) -> dict[str, Any] | None:
    """The ownership record (:data:`OUTPUT_MARKER`) of directory ``path`` as ``{"kind", "entries"}``, or
    ``None`` when it has none or it is unreadable. A record written before ``entries`` existed gives
    ``entries: None`` (the caller supplies the names its command writes)."""
    try:
        data = json.loads((Path(path) / OUTPUT_MARKER).read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError):
        return None
    if not isinstance(data, dict) or not isinstance(data.get("kind"), str):
        return None
    entries = data.get("entries")
    if entries is not None and not (isinstance(entries, list) and all(isinstance(e, str) for e in entries)):
        return None
    return {"kind": data["kind"], "entries": entries}


def output_kind(path: str | os.PathLike[str]) -> str | None:
    """The kind (``"mmots.train-sac"``, ...) recorded in a directory's :data:`OUTPUT_MARKER`, or ``None``."""
    record = read_output_record(path)
    return None if record is None else record["kind"]


def hold_lock(lock_path: str | os.PathLike[str], what: str) -> None:
    """Take the exclusive OS lock (``flock``) of the file ``lock_path`` for the rest of this process (or
    until :func:`release_locks`, which deletes the file); a lock another process holds raises ``ValueError``
    naming ``what`` and that process. The lock dies with its process, so a killed writer leaves at most an
    empty lock file, which the next writer takes over. A lock this process already holds is kept
    (re-claiming one's own output is not a second writer). Where the OS has no ``flock`` (Windows) nothing
    is locked."""
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not POSIX
        return
    key = os.path.abspath(lock_path)
    if key in _HELD:
        return
    while True:
        fd = os.open(key, os.O_RDWR | os.O_CREAT, 0o666)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as e:
            holder = ""
            with contextlib.suppress(OSError, ValueError):
                holder = f" (pid {int(os.read(fd, 32).decode().strip())})"
            os.close(fd)
            if e.errno not in (errno.EAGAIN, errno.EACCES, errno.EWOULDBLOCK):
                raise
            raise ValueError(
                f"{what} is being written by another mmots process{holder}; wait for it to finish or choose "
                "another path"
            ) from None
        try:  # the holder before may have deleted the file as it let go: lock the file that is there now
            same = os.stat(key).st_ino == os.fstat(fd).st_ino
        except FileNotFoundError:
            same = False
        if same:
            break
        os.close(fd)
    os.ftruncate(fd, 0)
    os.write(fd, f"{os.getpid()}\n".encode())
    _HELD[key] = fd


def _release(key: str) -> None:
    fd = _HELD.pop(key)
    with contextlib.suppress(OSError):
        os.unlink(key)  # still locked: a writer that opened it meanwhile sees it is gone and retries
    os.close(fd)


def release_locks(under: str | os.PathLike[str] | None = None) -> None:
    """Release (and delete the files of) the locks :func:`hold_lock` took in this process: all of them, or
    those at or under ``under``."""
    root = None if under is None else os.path.abspath(under)
    for key in list(_HELD):
        if root is None or key == root or key.startswith(root + os.sep):
            _release(key)


def releases_locks(fn: Callable[_P, _R]) -> Callable[_P, _R]:
    """Decorate a writer (``train_sac``, ``save_dataset``, ``reproduce``, ...): the output locks it took
    (:func:`claim_output_dir`, :func:`claim_replaced_dir`) are released when it returns or raises, so a
    later writer in another process is not refused for as long as this process lives."""

    @functools.wraps(fn)
    def wrapper(*args: _P.args, **kwargs: _P.kwargs) -> _R:
        before = set(_HELD)
        try:
            return fn(*args, **kwargs)
        finally:
            for key in set(_HELD) - before:
                _release(key)

    return wrapper


def _check_parents(path: Path, where: str, option: str) -> None:
    for parent in (path, *path.parents):
        if parent.exists() or parent.is_symlink():
            if parent != path and not parent.is_dir():
                raise ValueError(f"{where} lies under {str(parent)!r}, which is not a directory")
            break
    if path.exists() and not path.is_dir():
        raise ValueError(f"{where} is an existing file, not a directory; choose another {option}")


def _foreign(path: Path, entries: list[str], owned: Iterable[str]) -> list[str]:
    """The names in ``entries`` that are neither in ``owned`` nor a temporary of one of them."""
    owned = set(owned)
    temps = [_temp_pattern(path / name) for name in owned]
    return [e for e in entries if e not in owned and not any(t.match(e) for t in temps)]


def claim_output_dir(
    path: str | os.PathLike[str],
    kind: str,
    owned: Iterable[str],
    *,
    resume: bool = False,
    overwrite: bool = False,
    option: str = "out",
    flags: tuple[str, ...] = ("--resume", "--overwrite"),
) -> str:
    """Check, lock and claim ``path`` as the output directory of a command of ``kind``, before any work.

    The one rule of every writer: no command deletes or overwrites what it did not write.

    - a missing path or an empty directory is claimed (``"fresh"``): its ownership record
      (:data:`OUTPUT_MARKER`, listing ``owned``) is written before anything else;
    - a path that is not a directory (or lies under a file) is refused;
    - a non-empty directory whose ownership record does not name ``kind`` is refused: mmots cannot prove it
      wrote it (another tool's folder, a user's, an older mmots's without a record, another command's);
    - a run of ``kind`` needs ``resume`` (``"resume"``: the caller continues it; nothing is removed) or
      ``overwrite`` (``"overwrite"``: the entries the record lists are deleted, and only them; refused when
      the directory holds any other entry, named in the message).

    ``owned`` are the top-level names the writer creates (files or folders); the record, the lock and the
    temporaries of owned names (:func:`temp_sibling`) are owned too. The directory stays locked
    (:data:`OUTPUT_LOCK`, :func:`hold_lock`) until this process ends or calls :func:`release_locks`, so a
    second writer of it is refused in one line. ``flags`` name the options of the refusal message. Raises
    ``ValueError`` naming ``option`` and the path. Returns ``"fresh"``, ``"resume"`` or ``"overwrite"``.
    """
    path = Path(path)
    where = f"{option}: {str(path)!r}"
    _check_parents(path, where, option)
    mine = {OUTPUT_MARKER, OUTPUT_LOCK}
    owned = set(owned)

    def state_of() -> tuple[list[str], dict[str, Any] | None]:
        entries = sorted(p.name for p in path.iterdir()) if path.is_dir() else []
        record = read_output_record(path)
        # the lock, the record and a record being written (another writer's claim, an instant before ours)
        if _foreign(path, entries, mine) and (record is None or record["kind"] != kind):
            found = f"an output of {record['kind']}" if record else "not an mmots output directory"
            raise ValueError(
                f"{where} is not empty and is {found} (no {OUTPUT_MARKER} of {kind}); refusing to write into "
                f"it (choose another {option})"
            )
        return entries, record

    state_of()  # refuse a foreign folder before writing the lock file into it
    path.mkdir(parents=True, exist_ok=True)
    hold_lock(path / OUTPUT_LOCK, where)
    entries, record = state_of()  # again, under the lock: another writer may have claimed it meanwhile
    listed = set(owned if record is None or record["entries"] is None else record["entries"]) | mine
    if not [e for e in entries if e not in mine]:
        state = "fresh"
    elif resume:
        remove_dead_temporaries(path)  # what killed writers of this run left behind
        state = "resume"
    elif overwrite:
        foreign = _foreign(path, entries, listed)
        if foreign:
            raise ValueError(
                f"{where} holds files mmots did not write ({', '.join(foreign)}); refusing to overwrite it "
                f"(move them or choose another {option})"
            )
        for e in entries:
            if e not in mine:
                _remove(path / e)
        state = "overwrite"
    else:
        raise ValueError(
            f"{where} already holds a run of {kind}; pass {' or '.join(flags)} (or choose another {option})"
        )
    names = sorted(owned | mine | (set(record["entries"] or ()) if record and state == "resume" else set()))
    if record is None or record["kind"] != kind or record["entries"] != names:
        atomic_write_json(path / OUTPUT_MARKER, {"kind": kind, "entries": names})
    return state


def claim_replaced_dir(
    path: str | os.PathLike[str],
    kinds: Iterable[str],
    *,
    overwrite: bool = False,
    option: str = "out",
    what: str = "output",
) -> str:
    """Check and lock ``path``, a directory that :func:`atomic_dir` will replace whole, before any work.

    - missing, or an empty directory: ``"fresh"``;
    - a file, or under a file: refused;
    - a directory whose ownership record (written by ``atomic_dir(owner=...)``) names one of ``kinds`` and
      lists every entry it holds: replaced only with ``overwrite`` (``"overwrite"``), else refused;
    - anything else (no record, another kind, or an entry the record does not list, such as a user's
      ``notes.txt``, which the swap would delete): refused, naming what mmots cannot prove it wrote.

    The lock is the file ``.NAME.mmots-lock`` beside ``path`` (the directory itself is swapped), held as
    :func:`claim_output_dir` holds its own. ``what`` names the kind of directory in messages (``dataset``).
    """
    path = Path(path)
    where = f"{option}: {str(path)!r}"
    kinds = tuple(kinds)
    _check_parents(path, where, option)
    path.parent.mkdir(parents=True, exist_ok=True)
    hold_lock(path.with_name(f".{path.name}.mmots-lock"), where)
    if not path.exists() or not any(path.iterdir()):
        return "fresh"
    record = read_output_record(path)
    if record is None or record["kind"] not in kinds or record["entries"] is None:
        raise ValueError(
            f"{where} exists and is not an mmots {what} directory (no {OUTPUT_MARKER} of "
            f"{' or '.join(kinds)}: mmots cannot prove it wrote it); refusing to replace it (choose another "
            f"{option})"
        )
    foreign = _foreign(path, sorted(p.name for p in path.iterdir()), record["entries"])
    if foreign:
        raise ValueError(
            f"{where} holds files mmots did not write ({', '.join(foreign)}); refusing to replace it "
            f"(move them or choose another {option})"
        )
    if not overwrite:
        raise ValueError(
            f"{where} already holds a {what}; pass --overwrite to replace it (or choose another {option})"
        )
    return "overwrite"


def scratch_dir(path: str | os.PathLike[str], purpose: str) -> Path:
    """Create (or keep) the scratch directory ``path``, marked as mmots's with :data:`SCRATCH_MARKER`.

    A directory at ``path`` without the marker is not mmots's: ``ValueError`` naming it, nothing touched.
    Name scratch directories so that no user's file is likely to be there (``.OUT.mmots-work``).
    """
    path = Path(path)
    if path.exists() or path.is_symlink():
        if path.is_symlink() or not path.is_dir() or not (path / SCRATCH_MARKER).is_file():
            raise ValueError(
                f"scratch: {str(path)!r} exists and mmots did not make it (no {SCRATCH_MARKER}); move it away"
            )
        return path
    path.mkdir(parents=True)
    atomic_write_json(path / SCRATCH_MARKER, {"kind": "mmots.scratch", "purpose": purpose})
    return path


def remove_scratch(path: str | os.PathLike[str]) -> bool:
    """Delete the scratch directory ``path`` if it carries :data:`SCRATCH_MARKER` (mmots made it); True if so."""
    path = Path(path)
    if path.is_dir() and not path.is_symlink() and (path / SCRATCH_MARKER).is_file():
        shutil.rmtree(path, ignore_errors=True)
        return True
    return False
