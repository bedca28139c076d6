"""Atomic file output: write to a temporary file in the same folder, then rename.

A reader (or a resumed run) therefore never sees a half-written file under its final name.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING, TextIO

if TYPE_CHECKING:
    import numpy as np
    from numpy.typing import NDArray

__all__ = ["atomic_path", "atomic_text_file", "link_or_copy", "write_bytes_atomic",
           "write_jpeg_atomic", "write_png_atomic", "write_text_atomic"]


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


def write_png_atomic(path: str | os.PathLike[str], rgb: NDArray[np.uint8],
                     dpi: float | None = None) -> None:
    """Write an RGB (or grey) image as PNG, atomically, with its print size when ``dpi`` is given.

    The physical size is a pHYs chunk (pixels per metre), which printers and viewers read.

    Raises:
        DataError: If the image cannot be encoded.
    """
    import cv2

    from radioguide.errors import DataError

    img = rgb[..., ::-1] if rgb.ndim == 3 else rgb
    ok, buf = cv2.imencode(".png", img)
    if not ok:
        raise DataError(f"{path}: cannot encode PNG")
    data = buf.tobytes()
    write_bytes_atomic(path, data if dpi is None else _png_with_dpi(data, dpi))


def _png_with_dpi(png: bytes, dpi: float) -> bytes:
    """Insert a pHYs chunk after the IHDR chunk."""
    import struct
    import zlib

    ppm = round(dpi / 25.4 * 1000.0)  # pixels per metre
    data = struct.pack(">IIB", ppm, ppm, 1)
    chunk = struct.pack(">I", len(data)) + b"pHYs" + data
    chunk += struct.pack(">I", zlib.crc32(b"pHYs" + data) & 0xFFFFFFFF)
    ihdr_end = 8 + 8 + 13 + 4  # signature, IHDR length+type, IHDR data, CRC
    return png[:ihdr_end] + chunk + png[ihdr_end:]
