"""Files that hold a run's secrets: created owner-only, refused when anyone else may read them.

A secret (a MAVLink signing key, zenoh credentials) goes from the process that makes it to the
processes that use it as a *file path* on their command lines, never as a value: a command line
is readable by every user of the machine (``ps``, ``/proc/PID/cmdline``), and the launcher logs
it. The file is created with mode 0600 by :func:`write_secret_file` and read back only through
:func:`read_secret_file`, which refuses a file that grants its group or others any access, or
that belongs to another user.

The MAVLink 2 signing key file holds the 32-byte key as 64 hex digits and a newline
(:func:`write_signing_key_file`, :func:`read_signing_key_file`). Errors are
:class:`SecretFileError`, one line naming the file and what was expected; the content of a
secret file is never echoed in one.
"""

from __future__ import annotations

import os
import secrets
import stat
from pathlib import Path

__all__ = [
    "OWNER_ONLY",
    "SIGNING_KEY_BYTES",
    "SecretFileError",
    "decode_signing_key",
    "read_secret_file",
    "read_signing_key_file",
    "require_owner_only",
    "write_secret_file",
    "write_signing_key_file",
]

#: the mode of a secret file: read and write for its owner, nothing for anyone else
OWNER_ONLY = 0o600
#: the length of a MAVLink 2 signing key
SIGNING_KEY_BYTES = 32


class SecretFileError(Exception):
    """A secret file that cannot be written or read, is not owner-only, or holds something other
    than what was expected. The message is one line naming the file, never its content."""


def write_secret_file(path: Path, text: str) -> Path:
    """Create ``path`` with mode 0600 holding ``text`` (UTF-8); returns ``path``.

    The file is created exclusively (``O_CREAT | O_EXCL``): an existing file or symbolic link at
    ``path`` is never overwritten or followed. The mode is set at creation, so the secret is
    never in a file anyone else may read, whatever the umask.

    Raises:
        SecretFileError: ``path`` exists, or cannot be created or written.
    """
    path = Path(path)
    try:
        fd = os.open(path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, OWNER_ONLY)
    except FileExistsError:
        raise SecretFileError(f"{path}: already exists; a secret file is never "
                              f"overwritten") from None
    except OSError as exc:
        raise SecretFileError(f"{path}: cannot create: {exc.strerror}") from None
    try:
        os.fchmod(fd, OWNER_ONLY)  # a umask can only take bits away; make it exactly 0600
        data = text.encode("utf-8")
        while data:
            data = data[os.write(fd, data):]
    except OSError as exc:
        raise SecretFileError(f"{path}: cannot write: {exc.strerror}") from None
    finally:
        os.close(fd)
    return path


def _check_owner_only(path: Path, st: os.stat_result, what: str) -> None:
    if not stat.S_ISREG(st.st_mode):
        raise SecretFileError(f"{path}: not a regular file (expected {what})")
    if st.st_uid != os.geteuid():
        raise SecretFileError(f"{path}: owned by uid {st.st_uid}, not by this user "
                              f"(uid {os.geteuid()}); a {what} must be the user's own")
    mode = stat.S_IMODE(st.st_mode)
    if mode & 0o077:
        raise SecretFileError(f"{path}: mode {mode:04o} gives its group or others access; a "
                              f"{what} must be owner-only (chmod 600 {path})")


def require_owner_only(path: Path, what: str) -> None:
    """Check that ``path`` is a regular file of this user that its group and others cannot
    access (for a file someone else reads, such as a zenoh configuration holding a password).

    Raises:
        SecretFileError: missing, unreadable, another user's, or open to group or others.
    """
    path = Path(path)
    try:
        st = os.stat(path)
    except OSError as exc:
        raise SecretFileError(f"{path}: cannot read: {exc.strerror} (expected {what})") from None
    _check_owner_only(path, st, what)


def read_secret_file(path: Path, what: str) -> str:
    """The text (UTF-8) of the secret file ``path``, which must be owner-only.

    ``what`` names the expected content in errors (e.g. ``"MAVLink signing key file"``). The
    file is checked on the open descriptor (``fstat``), so what is checked is what is read.

    Raises:
        SecretFileError: missing or unreadable, not a regular file, another user's, open to its
            group or others (any of the 0o077 bits), or not UTF-8.
    """
    path = Path(path)
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError as exc:
        raise SecretFileError(f"{path}: cannot read: {exc.strerror} (expected {what})") from None
    try:
        _check_owner_only(path, os.fstat(fd), what)
        chunks: list[bytes] = []
        while chunk := os.read(fd, 65536):
            chunks.append(chunk)
    except OSError as exc:
        raise SecretFileError(f"{path}: cannot read: {exc.strerror} (expected {what})") from None
    finally:
        os.close(fd)
    try:
        return b"".join(chunks).decode("utf-8")
    except UnicodeDecodeError:
        raise SecretFileError(f"{path}: not UTF-8 text (expected {what})") from None


# --------------------------------------------------------------------------- signing keys


def decode_signing_key(text: str) -> bytes:
    """The MAVLink 2 signing key written as 64 hex digits (surrounding whitespace ignored).

    Raises:
        ValueError: not exactly 64 hex digits; the message says which, without the text.
    """
    digits = text.strip()
    expected = f"expected {2 * SIGNING_KEY_BYTES} hex digits (a {SIGNING_KEY_BYTES}-byte key)"
    try:
        key = bytes.fromhex(digits)
    except ValueError:
        raise ValueError(f"{expected}, got characters that are not hex digits") from None
    if len(key) != SIGNING_KEY_BYTES or len(digits) != 2 * SIGNING_KEY_BYTES:
        raise ValueError(f"{expected}, got {len(digits)} characters")
    return key


def write_signing_key_file(path: Path) -> bytes:
    """Create ``path`` (mode 0600, exclusively) holding a new random 32-byte MAVLink 2 signing
    key (:func:`secrets.token_bytes`) as 64 hex digits and a newline; returns the key.

    Raises:
        SecretFileError: see :func:`write_secret_file`.
    """
    key = secrets.token_bytes(SIGNING_KEY_BYTES)
    write_secret_file(path, key.hex() + "\n")
    return key


def read_signing_key_file(path: Path) -> bytes:
    """The MAVLink 2 signing key in ``path``: 64 hex digits (a trailing newline allowed), in an
    owner-only file.

    Raises:
        SecretFileError: see :func:`read_secret_file`; or the content is not 64 hex digits.
    """
    what = "MAVLink signing key file"
    text = read_secret_file(path, what)
    try:
        return decode_signing_key(text)
    except ValueError as exc:
        raise SecretFileError(f"{path}: {exc} (a {what})") from None
