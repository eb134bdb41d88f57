"""The report's one file writer, with the same fault hooks as posebench's C++ writer (docs/faults.md).

Every output file goes to "<path>.tmp-<pid>" (keeping the extension, so matplotlib and Pillow still
pick the format), is flushed and fsynced, then renamed over `path`: a reader sees the old file or the
whole new one. On failure the temporary is removed and OSError names the path and errno text.

POSEBENCH_CRASH_AT=<n>: the n-th write stops half-way and the process gets SIGKILL.
POSEBENCH_FAIL_WRITE_AT=<n>: the n-th write fails with ENOSPC after half its bytes.
"""

from __future__ import annotations

import errno
import os
import signal

_count = 0


def _env(name: str) -> int:
    try:
        n = int(os.environ.get(name, "") or 0)
    except ValueError:
        return 0
    return n if n > 0 else 0


def _next_fault() -> str | None:
    global _count
    crash_at, fail_at = _env("POSEBENCH_CRASH_AT"), _env("POSEBENCH_FAIL_WRITE_AT")
    if not crash_at and not fail_at:
        return None
    _count += 1
    if _count == crash_at:
        return "crash"
    if _count == fail_at:
        return "fail"
    return None


def temp_path(path: str) -> str:
    """Where a writer that needs a file name (matplotlib, Pillow) writes before commit()."""
    base, ext = os.path.splitext(path)
    return f"{base}.tmp-{os.getpid()}{ext}"


def _sync_dir(d: str) -> None:
    try:
        fd = os.open(d or ".", os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def commit(tmp: str, path: str) -> None:
    """Counts one durable write: fsyncs `tmp` (already written by someone else) and renames it to `path`."""
    fault = _next_fault()
    try:
        if fault:
            size = os.path.getsize(tmp)
            with open(tmp, "r+b") as f:
                f.truncate(size // 2)  # what a write cut short leaves
                f.flush()
                os.fsync(f.fileno())
            if fault == "crash":
                os.kill(os.getpid(), signal.SIGKILL)
            raise OSError(errno.ENOSPC, f"{os.strerror(errno.ENOSPC)} (injected by POSEBENCH_FAIL_WRITE_AT)")
        with open(tmp, "rb") as f:
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except OSError as e:
        _discard(tmp)
        raise OSError(e.errno, f"{path}: write failed: {e.strerror or e}") from e
    _sync_dir(os.path.dirname(path))


def _discard(tmp: str) -> None:
    try:
        os.unlink(tmp)
    except FileNotFoundError:
        pass


def write_with(path: str, write) -> None:
    """Durably write `path` through `write(tmp_path)` (e.g. a matplotlib save): the temporary is removed on
    any failure, and committed (fsync + rename) on success."""
    tmp = temp_path(path)
    try:
        write(tmp)
    except BaseException:
        _discard(tmp)
        raise
    commit(tmp, path)


def write_bytes(path: str, data: bytes) -> None:
    tmp = temp_path(path)
    try:
        with open(tmp, "wb") as f:
            f.write(data)
            f.flush()
    except OSError as e:
        _discard(tmp)
        raise OSError(e.errno, f"{path}: write failed: {e.strerror or e}") from e
    commit(tmp, path)


def write_text(path: str, text: str) -> None:
    write_bytes(path, text.encode("utf-8"))


def remove_stale_temporaries(folder: str) -> list[str]:
    """Removes "*.tmp-<pid>*" files in `folder` whose process is gone (left by a killed report)."""
    removed = []
    try:
        names = os.listdir(folder)
    except OSError:
        return removed
    for name in names:
        at = name.rfind(".tmp-")
        if at <= 0:
            continue
        pid = name[at + 5:].split(".", 1)[0]
        if not pid.isdigit() or _alive(int(pid)):
            continue
        try:
            os.unlink(os.path.join(folder, name))
            removed.append(os.path.join(folder, name))
        except OSError:
            pass
    return removed


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True
