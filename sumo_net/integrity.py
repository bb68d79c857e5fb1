"""Content checks of zip files (``.npz``) before they are parsed: a flipped bit is found, not loaded.

NumPy parses a ``.npy`` member's header (with Python's tokenizer) before zip's CRC of that member is
checked, so a flipped bit there escaped as ``tokenize.TokenError``; a bit flipped in zip's own metadata
(timestamps, attributes, sizes that still parse) is covered by no CRC at all and loaded silently.

* :func:`seal` (:func:`seal_file` for a file on disk) puts the SHA-256 of a zip file's bytes in its
  archive comment (``sha256:<hex>``, the last 71 bytes; zip readers ignore the comment), so that every
  byte of the file is covered;
* :func:`check_zip` checks a file before anything parses it: a sealed file against its hash, an unsealed
  one (written before the seal existed, or by a writer that does not seal) by reading every member to
  its end, which checks zip's CRC of each. Problems raise :class:`IntegrityError` (a ``ValueError``);
  callers name the file in their own error.
"""

from __future__ import annotations

import hashlib
import os
import re
import zipfile
from pathlib import Path

_EOCD = b"PK\x05\x06"  # zip's end-of-central-directory record: 22 bytes, then the comment
_SEAL = re.compile(rb"sha256:[0-9a-f]{64}")
SEAL_SIZE = 71


class IntegrityError(ValueError):
    """A zip file whose bytes do not match its seal, or whose members fail zip's CRC."""


def seal(blob: bytes) -> bytes:
    """``blob`` (a zip file without an archive comment) with its SHA-256 as the comment."""
    if len(blob) < 22 or blob[-22:-18] != _EOCD or blob[-2:] != b"\0\0":
        raise ValueError("seal: expected a zip file without an archive comment")
    body = blob[:-2]
    digest = hashlib.sha256(body).hexdigest().encode()
    return body + SEAL_SIZE.to_bytes(2, "little") + b"sha256:" + digest


def seal_file(path: str | Path) -> None:
    """Seal the zip file ``path`` in place (as :func:`seal`, without reading it into memory)."""
    path = Path(path)
    h = hashlib.sha256()
    with path.open("r+b") as f:
        size = f.seek(0, 2)
        f.seek(max(0, size - 22))
        end = f.read(22)
        if size < 22 or end[:4] != _EOCD or end[-2:] != b"\0\0":
            raise ValueError(f"{path}: seal_file expects a zip file without an archive comment")
        f.seek(0)
        left = size - 2
        while left > 0:
            chunk = f.read(min(left, 1 << 20))
            h.update(chunk)
            left -= len(chunk)
        f.seek(size - 2)
        f.write(SEAL_SIZE.to_bytes(2, "little") + b"sha256:" + h.hexdigest().encode())
        f.flush()
        os.fsync(f.fileno())


def _tail(path: Path) -> tuple[int, bytes]:
    size = path.stat().st_size
    with path.open("rb") as f:
        start = max(0, size - (22 + 65535))
        f.seek(start)
        return start, f.read()


def check_zip(path: str | Path) -> bool:
    """Check ``path`` before it is parsed; True if it is sealed (and matches), False if it is unsealed
    and every member passes zip's CRC.

    Raises:
        IntegrityError: not a zip file, a seal that does not match, a damaged end record, or a member
            that fails its CRC or cannot be read.
        OSError: the file cannot be read.
    """
    path = Path(path)
    start, tail = _tail(path)
    at = tail.rfind(_EOCD)
    if at < 0 or len(tail) - at < 22:
        raise IntegrityError("not a zip file (no end record)")
    comment = tail[at + 22 :]
    if int.from_bytes(tail[at + 20 : at + 22], "little") != len(comment):
        raise IntegrityError("corrupt (the zip end record does not match the file's end)")
    if comment:
        if len(comment) != SEAL_SIZE or not _SEAL.fullmatch(comment):
            raise IntegrityError("corrupt (its archive comment is not a sha256 seal)")
        h = hashlib.sha256()
        left = start + at + 20
        with path.open("rb") as f:
            while left > 0:
                chunk = f.read(min(left, 1 << 20))
                if not chunk:
                    break
                h.update(chunk)
                left -= len(chunk)
        if h.hexdigest().encode() != comment[7:]:
            raise IntegrityError("corrupt (its content does not match the SHA-256 it was sealed with)")
        return True
    try:
        with zipfile.ZipFile(path) as z:
            bad = z.testzip()  # reads every member to its end: zip checks each one's CRC
    except (zipfile.BadZipFile, zipfile.LargeZipFile, EOFError, ValueError, NotImplementedError) as exc:
        raise IntegrityError(f"corrupt zip ({type(exc).__name__}: {exc})") from None
    except Exception as exc:  # zlib.error and whatever a damaged member's decompression raises
        raise IntegrityError(f"corrupt zip member ({type(exc).__name__}: {exc})") from None
    if bad is not None:
        raise IntegrityError(f"corrupt (member {bad!r} fails its CRC)")
    return False
