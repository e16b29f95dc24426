"""The per-run secrets of ``coopnav run --secure``: a MAVLink 2 signing key and zenoh
credentials, made for the run and gone with it.

Both live in ``<run folder>/secrets`` (mode 0700), each file mode 0600 (written by
:func:`vehicles.secretfiles.write_signing_key_file` and
:func:`fusion.bus.config.write_credentials_file`, which refuse to overwrite): every child is given
their paths (``--signing-key-file``, ``--zenoh-credentials``), never their contents, so
neither is on a command line, in a log or on the bus (hence in the MCAP). They are removed
when the run ends; what was recorded stays readable without them.
"""

from __future__ import annotations

import logging
import os
from pathlib import Path

from vehicles.secretfiles import write_signing_key_file
from fusion.bus.config import write_credentials_file

log = logging.getLogger(__name__)

SECRETS_DIR = "secrets"


class RunSecrets:
    """The signing key and zenoh credentials files of one run (see the module docstring)."""

    def __init__(self, run_dir: Path) -> None:
        self.dir = run_dir / SECRETS_DIR
        self.key_file = self.dir / "mavlink-signing.key"
        self.credentials_file = self.dir / "zenoh.credentials"

    def create(self) -> "RunSecrets":
        """Make the folder (0700) and both files (0600), fresh."""
        self.dir.mkdir(mode=0o700, parents=True)
        os.chmod(self.dir, 0o700)  # whatever the umask
        write_signing_key_file(self.key_file)
        write_credentials_file(self.credentials_file)
        return self

    def zenoh_args(self) -> tuple[str, ...]:
        return ("--zenoh-credentials", str(self.credentials_file))

    def signing_args(self) -> tuple[str, ...]:
        return ("--signing-key-file", str(self.key_file))

    def remove(self) -> None:
        """Delete both files and the folder (what is missing already is passed over)."""
        for path in (self.key_file, self.credentials_file):
            try:
                path.unlink()
            except FileNotFoundError:
                pass
        try:
            self.dir.rmdir()
        except OSError as exc:
            log.warning("run: %s not removed: %s", self.dir, exc)
