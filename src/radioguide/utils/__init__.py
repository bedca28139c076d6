"""Small shared helpers: atomic file output and NaN-safe JSON."""

from radioguide.utils.atomic import atomic_path, write_bytes_atomic, write_text_atomic
from radioguide.utils.jsonio import dumps_clean, to_jsonable, write_json_atomic

__all__ = [
    "atomic_path",
    "dumps_clean",
    "to_jsonable",
    "write_bytes_atomic",
    "write_json_atomic",
    "write_text_atomic",
]
