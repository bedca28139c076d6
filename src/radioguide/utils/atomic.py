"""Atomic file output: write to a temporary file in the same folder, then rename.

A reader (or a resumed run) therefore never sees a half-written file under its final name.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import TextIO

__all__ = ["atomic_path", "atomic_text_file", "link_or_copy", "write_bytes_atomic",
           "write_jpeg_atomic", "write_text_atomic"]


@contextlib.contextmanager
def atomic_path(final_path: str | os.PathLike[str]) -> Iterator[Path]:
    """Yield a temporary path next to ``final_path``; rename it into place on success.

    The temporary name keeps the final suffix, so writers that pick a format from the suffix
    (``cv2.imwrite``, ``numpy.save``, ``cv2.VideoWriter``) behave as they would on the final name.
    On an exception the temporary file is removed and ``final_path`` is left untouched.

    Args:
        final_path: Where the file must end up.

    Yields:
        The temporary path to write to.
    """
    final = Path(final_path)
    final.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp_name = tempfile.mkstemp(prefix=f".{final.stem}.", suffix=f".tmp{final.suffix}",
                                    dir=final.parent)
    os.close(fd)
    tmp = Path(tmp_name)
    try:
        yield tmp
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600; give the usual permissions
        os.replace(tmp, final)
    finally:
        if tmp.exists():
            tmp.unlink()


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def write_bytes_atomic(final_path: str | os.PathLike[str], data: bytes) -> None:
    """Write ``data`` to ``final_path`` atomically.

    Args:
        final_path: Destination file.
        data: Bytes to write.
    """
    with atomic_path(final_path) as tmp:
        tmp.write_bytes(data)


@contextlib.contextmanager
def atomic_text_file(final_path: str | os.PathLike[str]) -> Iterator[TextIO]:
    """A UTF-8 text file open for writing, renamed into place when the block ends normally.

    Written under a temporary name; nothing is left when the block raises.
    """
    with atomic_path(final_path) as tmp, open(tmp, "w", encoding="utf-8") as fh:
        yield fh


def write_text_atomic(final_path: str | os.PathLike[str], text: str) -> None:
    """Write UTF-8 ``text`` to ``final_path`` atomically.

    Args:
        final_path: Destination file.
        text: Text to write.
    """
    write_bytes_atomic(final_path, text.encode("utf-8"))


def write_jpeg_atomic(src: str | os.PathLike[str], dst: str | os.PathLike[str],
                      quality: int = 95) -> None:
    """Re-encode the image file ``src`` as a JPEG at ``dst``, atomically.

    Raises:
        DataError: If ``src`` is missing or unreadable.
    """
    import cv2

    from radioguide.errors import DataError

    img = cv2.imread(str(src), cv2.IMREAD_COLOR)
    if img is None:
        raise DataError(f"{src}: missing or unreadable image")
    with atomic_path(dst) as tmp:
        cv2.imwrite(str(tmp), img, [cv2.IMWRITE_JPEG_QUALITY, quality])


def link_or_copy(src: str | os.PathLike[str], dst: str | os.PathLike[str]) -> None:
    """Hard-link ``src`` to ``dst`` (replacing it); copy where the file system has no links."""
    s, d = Path(src), Path(dst)
    d.parent.mkdir(parents=True, exist_ok=True)
    if d.exists():
        d.unlink()
    try:
        os.link(s, d)
    except OSError:
        with atomic_path(d) as tmp:
            tmp.write_bytes(s.read_bytes())
