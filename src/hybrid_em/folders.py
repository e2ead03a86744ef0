"""Names that become folders (a flight's ``--name``, a campaign's ``name``): one path component,
so that what is written stays inside its output folder."""

from __future__ import annotations

__all__ = ["check_folder_name"]


def check_folder_name(what: str, name: str) -> str:
    """``name`` if it is a single folder name; ValueError naming ``what`` and the rule if it
    is empty, '.' or '..', or holds a path separator or a NUL."""
    if not isinstance(name, str) or not name or name in (".", "..") \
            or any(c in name for c in ("/", "\\", "\0")):
        raise ValueError(f"{what}={name!r}: must be a single folder name (not empty, no '/' "
                         "or '\\', not '.' or '..')")
    return name
