"""File safety for the command line and the configuration readers (configs and data may come
from someone else).

Reading: :func:`read_bytes` accepts a regular file only (a FIFO, a directory, a device such as
``/dev/zero`` is refused before anything is read: the file is opened non-blocking and checked
with ``fstat``), of at most a size limit, and reads at most that many bytes.

Writing: an output directory is never a symlink, an output file is never a symlink (opened with
``O_NOFOLLOW``) and an existing file is overwritten only when the caller says so (``--force``);
a directory named by a configuration file must be relative and stay inside the current
directory (no ``..``). Every refusal is an :class:`tg1d.InputError` naming the file.
"""

from __future__ import annotations

import errno
import os
import stat
from pathlib import Path
from typing import IO, Iterable, Optional, Union

from ._tg1d import InputError

__all__ = ["CONFIG_LIMIT", "DATA_LIMIT", "read_bytes", "read_text", "check_config_dir", "prepare_out",
           "check_target", "open_write", "write_bytes", "write_text", "os_error_message"]

#: the largest configuration file read (bytes)
CONFIG_LIMIT = 4 << 20
#: the largest data file read (CSV samples, observations, a state .npz; bytes)
DATA_LIMIT = 64 << 20

_O_NOFOLLOW = getattr(os, "O_NOFOLLOW", 0)
_O_NONBLOCK = getattr(os, "O_NONBLOCK", 0)
_O_BINARY = getattr(os, "O_BINARY", 0)


def _mib(n: int) -> str:
    return f"{n / (1 << 20):g} MiB"


def os_error_message(e: OSError) -> str:
    """``strerror`` of an OSError with a hint for the common cases."""
    text = e.strerror or str(e)
    if e.errno == errno.ENAMETOOLONG:
        return f"{text} -- give a shorter path"
    if e.errno in (errno.EACCES, errno.EPERM):
        return f"{text} -- check the permissions"
    return text


def _kind(mode: int) -> str:
    if stat.S_ISDIR(mode):
        return "a directory"
    if stat.S_ISFIFO(mode):
        return "a FIFO (named pipe)"
    if stat.S_ISCHR(mode):
        return "a character device"
    if stat.S_ISBLK(mode):
        return "a block device"
    if stat.S_ISSOCK(mode):
        return "a socket"
    return "not a regular file"


def read_bytes(path: Union[str, Path], key: str, limit: int, where: str = "", error: type = InputError) -> bytes:
    """The content of the regular file ``path`` (at most ``limit`` bytes). ``key`` names the
    input in the error (``config``, ``observations.file``, ...), ``where`` follows it (`` in
    c.toml``)."""
    path = Path(path)
    pre = f"invalid input `{key}`{where}: "
    try:
        fd = os.open(path, os.O_RDONLY | _O_NONBLOCK | _O_BINARY)
    except FileNotFoundError:
        raise error(f"{pre}{path} does not exist -- check the path") from None
    except OSError as e:
        raise error(f"{pre}cannot open {path}: {os_error_message(e)}") from None
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            raise error(f"{pre}{path} is {_kind(st.st_mode)}, not a regular file -- give the path of a file")
        if st.st_size > limit:
            raise error(f"{pre}{path} is {st.st_size} bytes, more than the limit of {_mib(limit)} "
                             f"for this kind of file -- give a smaller file")
        chunks = []
        total = 0
        while True:
            try:
                b = os.read(fd, min(1 << 20, limit + 1 - total))
            except OSError as e:
                raise error(f"{pre}cannot read {path}: {os_error_message(e)}") from None
            if not b:
                break
            chunks.append(b)
            total += len(b)
            if total > limit:  # grew while being read
                raise error(f"{pre}{path} is more than the limit of {_mib(limit)} for this kind of file "
                                 "-- give a smaller file")
        return b"".join(chunks)
    finally:
        os.close(fd)


def decode(data: bytes, path: Union[str, Path], key: str, where: str = "", error: type = InputError) -> str:
    """UTF-8 text of ``data`` (a BOM dropped); an error names the file, the line and the column of
    the first byte that is not UTF-8, not the content."""
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as e:
        head = data[: e.start]
        line = head.count(b"\n") + 1
        col = e.start - (head.rfind(b"\n") + 1) + 1
        what = " (it looks like an NPZ / zip archive)" if data[:4] == b"PK\x03\x04" else ""
        raise error(f"invalid input `{key}`{where}: {path}:{line}:{col}: not UTF-8 text{what} -- "
                         "give a text file") from None
    return text[1:] if text.startswith("\ufeff") else text


def read_text(path: Union[str, Path], key: str, limit: int, where: str = "", error: type = InputError) -> str:
    return decode(read_bytes(path, key, limit, where, error), path, key, where, error)


# -- writing -----------------------------------------------------------------------------------


def check_config_dir(value: str, key: str, where: str = "", error: type = InputError) -> Path:
    """A directory named in a configuration file: relative, without ``..``, inside the current
    directory (resolved against it, not against the configuration's directory)."""
    p = Path(value)
    pre = f"invalid input `{key}`{where}: "
    if p.is_absolute() or p.drive or p.anchor:
        raise error(f"{pre}{value!r} is an absolute path: a configuration writes only inside the current "
                         "directory -- give a relative directory, or choose any directory with --out")
    if ".." in p.parts:
        raise error(f"{pre}{value!r} climbs out with '..': a configuration writes only inside the current "
                         "directory -- give a directory below it, or choose any directory with --out")
    if not value.strip():
        raise error(f"{pre}is empty -- give a directory name such as \"tg1d-run-out\" (\".\" for the current "
                    "directory)")
    return p


def prepare_out(out: Path, key: str, names: Iterable[str], force: bool, inside_cwd: bool = False) -> Path:
    """Check, before any work, that the outputs ``names`` can be written into ``out``: ``out`` is
    not a symlink (nor, when ``inside_cwd``, any directory on the way to it from the current
    directory), is a directory or can be made one, and no output exists unless ``force`` (a
    symlink is refused even then). Makes the directory. Returns ``out``."""
    pre = f"invalid input `{key}`: "
    parts = out.parts if inside_cwd else (out.parts[-1:] if out.parts else ())
    base = Path() if inside_cwd else out.parent
    cur = base
    for part in parts:
        cur = cur / part
        if cur.is_symlink():
            raise InputError(f"{pre}{cur} is a symlink: outputs are never written through one -- give a real "
                             "directory")
    if out.exists() and not out.is_dir():
        raise InputError(f"{pre}{out} exists and is not a directory")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise InputError(f"{pre}cannot make the directory {out}: {os_error_message(e)}") from None
    if out.is_symlink():  # made in between
        raise InputError(f"{pre}{out} is a symlink: outputs are never written through one")
    if not os.access(out, os.W_OK | os.X_OK):
        raise InputError(f"{pre}cannot write into {out}: permission denied -- choose another directory with --out")
    for n in names:
        check_target(out / n, force)
    return out


def check_target(p: Path, force: bool) -> None:
    """``p`` may be written: not a symlink, and absent unless ``force``."""
    if p.is_symlink():
        raise InputError(f"invalid output {p}: is a symlink, and outputs are never written through one "
                         "(not even with --force) -- remove it or choose another directory with --out")
    if p.exists():
        if p.is_dir():
            raise InputError(f"invalid output {p}: a directory is in the way -- remove it or choose another "
                             "directory with --out")
        if not force:
            raise InputError(f"invalid output {p}: exists -- give --force to overwrite it, or choose another "
                             "directory with --out")


def open_write(p: Path, force: bool) -> IO[bytes]:
    """``p`` opened for writing without following a symlink; created, or truncated if ``force``."""
    check_target(p, force)
    flags = os.O_WRONLY | os.O_CREAT | _O_NOFOLLOW | _O_BINARY | (os.O_TRUNC if force else os.O_EXCL)
    try:
        fd = os.open(p, flags, 0o644)
    except FileExistsError:
        raise InputError(f"invalid output {p}: exists -- give --force to overwrite it") from None
    except OSError as e:
        if e.errno == errno.ELOOP:
            raise InputError(f"invalid output {p}: is a symlink, and outputs are never written through one") from None
        raise InputError(f"invalid output {p}: cannot write: {os_error_message(e)}") from None
    return os.fdopen(fd, "wb")


def write_bytes(p: Path, data: bytes, force: bool) -> Path:
    with open_write(p, force) as fh:
        fh.write(data)
    return p


def write_text(p: Path, text: str, force: bool) -> Path:
    return write_bytes(p, text.encode("utf-8"), force)


def savez(p: Path, force: bool, **arrays) -> Path:
    import numpy as np

    with open_write(p, force) as fh:
        np.savez(fh, **arrays)
    return p


def load_npz(path: Union[str, Path], key: str, limit: int = DATA_LIMIT, where: str = "") -> "dict":
    """The arrays of an ``.npz`` file read as :func:`read_bytes` (no pickles)."""
    import io
    import zipfile

    import numpy as np

    data = read_bytes(path, key, limit, where)
    try:
        with np.load(io.BytesIO(data), allow_pickle=False) as z:
            if not hasattr(z, "files"):
                raise ValueError("not an .npz archive")
            return {k: z[k] for k in z.files}
    except (OSError, ValueError, EOFError, zipfile.BadZipFile, KeyError) as e:
        raise InputError(f"invalid input `{key}`{where}: cannot read {path} as .npz ({type(e).__name__}) -- give "
                         "an .npz that tg1d wrote") from None


def savefig(fig, p: Union[str, Path], dpi: int) -> Path:
    """``fig.savefig`` without following a symlink at ``p`` (an existing regular file is replaced:
    the command line checked ``--force`` before the work)."""
    p = Path(p)
    with open_write(p, force=True) as fh:
        fig.savefig(fh, dpi=dpi, format=p.suffix[1:] or "png")
    return p
