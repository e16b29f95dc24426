"""How a coopnav bus joins zenoh: :class:`BusConfig`, per-run credentials, and the user's own
zenoh configuration. :mod:`fusion.bus.session` opens a session of it; see that module for modes, endpoints and
scouting.

Authentication: per-run credentials
-----------------------------------
With ``BusConfig.credentials`` (a credentials file, :func:`write_credentials_file`) the session
uses zenoh's user-password authentication (config ``transport/auth/usrpwd``: ``user``,
``password``, ``dictionary_file``) both ways: it presents the file's user and password on every
connection it opens, and it requires them on every connection it accepts, on its configured
``listen`` endpoints and on the loopback ephemeral one alike (the file is also its
``dictionary_file``: the one user it accepts). A session without the credentials, or with other
ones, cannot join: the transport is refused while it is being established, so it receives nothing
and nothing it puts reaches the run, and since it never joins it learns no peer's locators by
gossip. A session *with* credentials does not join a listener that does not require them either.
zenoh's user-password scheme authenticates the connecting side only (an HMAC of the password over
the listener's nonce) and encrypts nothing; see docs/security.md for what that leaves open, and
TLS through ``zenoh_config``. With credentials, a peer opens a transport to a peer it learns of by
gossip only if its zenoh id is the greater (``scouting/gossip/autoconnect_strategy``,
:data:`GOSSIP_STRATEGY`): with zenoh's default both sides open at once, and two overlapping
authenticated handshakes can drop the pair's transport for good.

The credentials file is one line ``user:password`` (a newline after it allowed; neither part
holds ``:`` or white space), which is also a valid zenoh ``dictionary_file``. It must be owner-only
(mode 0600): a file its group or others may access is refused (:class:`BusError` naming it). The
password never appears in a log line, an error or a ``repr`` (the config shows the file's path),
but it is in the ``zenoh.Config`` that :meth:`BusConfig.to_zenoh` returns, whose ``str()`` shows
it: never log that object, nor turn on zenoh's own debug log (``zenoh.init_log_from_env_or``),
which prints it when a session opens.

The user's zenoh configuration
------------------------------
``BusConfig.zenoh_config`` names a zenoh configuration file (JSON5, JSON or YAML, by its
``.json5``, ``.json`` or ``.yaml`` name; ``zenoh.Config.from_file``): routers, TLS, access control,
anything zenoh takes. coopnav's settings are applied on top of it *only where the file does not
set them*, key by key: ``mode``, ``connect/endpoints``, ``listen/endpoints`` (with the loopback
default of a peer), ``scouting/multicast/enabled`` and, with credentials,
``scouting/gossip/autoconnect_strategy``. What the file sets wins, and
:meth:`fusion.bus.session.Bus.open` logs which of this config's values it replaced. Authentication is the
exception: credentials given while the file also sets ``transport/auth/usrpwd`` is an error, not
a silent choice. A file that holds a secret inline (``transport/auth/usrpwd/password``,
``transport/auth/pubkey/private_key_pem``) must be owner-only like a credentials file.
"""

from __future__ import annotations

import json
import re
import secrets
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import zenoh

from vehicles.secretfiles import (SecretFileError, read_secret_file, require_owner_only,
                                  write_secret_file)

__all__ = [
    "GOSSIP_STRATEGY",
    "GOSSIP_STRATEGY_KEY",
    "LOOPBACK_LISTEN",
    "BusConfig",
    "BusError",
    "Mode",
    "ZenohCredentials",
    "read_credentials_file",
    "write_credentials_file",
    "zenoh_reason",
]

Mode = Literal["peer", "client"]
_MODES: tuple[str, ...] = ("peer", "client")


#: Where a peer with no ``listen`` endpoint listens: an ephemeral port on loopback.
LOOPBACK_LISTEN = "tcp/127.0.0.1:0"


class BusError(Exception):
    """A bus failure: invalid configuration or endpoint, a session that cannot open, an invalid
    key expression, or use of a bus that is not open."""


# --------------------------------------------------------------------------- credentials


#: what a credentials file holds, for errors
CREDENTIALS_WHAT = "zenoh credentials file"
#: a credentials file's line: neither the user nor the password holds ':' or white space
_CREDENTIALS_LINE = re.compile(r"([^:\s]+):([^:\s]+)")


@dataclass(frozen=True)
class ZenohCredentials:
    """A zenoh user name and password (user-password authentication); ``repr`` leaves the
    password out."""

    user: str
    password: str = field(repr=False)

    def __post_init__(self) -> None:
        if not _CREDENTIALS_LINE.fullmatch(f"{self.user}:{self.password}"):
            raise BusError("zenoh credentials: the user and the password must be non-empty, "
                           "without ':' or white space")

    @classmethod
    def new(cls) -> "ZenohCredentials":
        """A random user (``coopnav-`` and 16 hex digits) and password (32 random bytes,
        URL-safe base64) from :mod:`secrets`."""
        return cls(f"coopnav-{secrets.token_hex(8)}", secrets.token_urlsafe(32))


def write_credentials_file(path: Path, credentials: ZenohCredentials | None = None
                           ) -> ZenohCredentials:
    """Create the credentials file ``path`` (mode 0600, exclusively: never over an existing
    file) holding ``credentials``, by default new random ones (:meth:`ZenohCredentials.new`);
    returns what it wrote. The file is one line ``user:password`` and a newline.

    Raises:
        BusError: ``path`` exists or cannot be written (one line naming it).
    """
    credentials = credentials if credentials is not None else ZenohCredentials.new()
    try:
        write_secret_file(Path(path), f"{credentials.user}:{credentials.password}\n")
    except SecretFileError as exc:
        raise BusError(str(exc)) from None
    return credentials


def read_credentials_file(path: Path) -> ZenohCredentials:
    """The user and password in the credentials file ``path``.

    Raises:
        BusError: the file is missing or unreadable, not owner-only (any group or other
            permission bit), another user's, or not one line ``user:password`` (the error names
            the file, never its content).
    """
    path = Path(path)
    try:
        text = read_secret_file(path, CREDENTIALS_WHAT)
    except SecretFileError as exc:
        raise BusError(str(exc)) from None
    line = text[:-1] if text.endswith("\n") else text
    found = _CREDENTIALS_LINE.fullmatch(line)
    if found is None:
        raise BusError(f"{path}: expected one line user:password, neither part empty nor "
                       f"holding ':' or white space (a {CREDENTIALS_WHAT})")
    return ZenohCredentials(found.group(1), found.group(2))


# --------------------------------------------------------------------------- configuration


#: what a zenoh configuration file is, for errors
ZENOH_CONFIG_WHAT = "a zenoh configuration: JSON5, JSON or YAML named *.json5, *.json or *.yaml"
#: keys of a zenoh configuration that hold a secret inline: such a file must be owner-only
_INLINE_SECRET_KEYS = ("transport/auth/usrpwd/password", "transport/auth/pubkey/private_key_pem")
#: with credentials, only the peer of the greater zenoh id opens a transport to a peer learnt by
#: gossip. With zenoh's default ("always") both open one at once, and when both authenticated
#: handshakes overlap, each side refuses the other's as a duplicate and *both* transports are
#: dropped, for good: 2 to 5 pairs in 100 on loopback with user-password authentication (none in
#: 200 without), never in 150 with "greater-zid" (docs/security.md)
GOSSIP_STRATEGY_KEY = "scouting/gossip/autoconnect_strategy"
GOSSIP_STRATEGY = {"peer": {"to_peer": "greater-zid", "to_router": "always"}}
_USRPWD_KEYS = tuple(f"transport/auth/usrpwd/{k}" for k in ("user", "password",
                                                             "dictionary_file"))


@dataclass(frozen=True)
class BusConfig:
    """How a :class:`fusion.bus.session.Bus` joins the zenoh network (modes, endpoints and scouting in
    :mod:`fusion.bus`'s documentation, credentials and the user's file in this module's).

    Validated when built: an unknown ``mode``, an endpoint that is not of the form
    ``<protocol>/<address>``, or a ``credentials`` or ``zenoh_config`` file that is missing,
    unreadable, invalid or (credentials) not owner-only raises :class:`BusError`. Lists are
    accepted for the endpoint fields and stored as tuples, strings for the files and stored as
    paths. The files are read again by every :meth:`to_zenoh`; ``repr`` shows their paths only.

    Attributes:
        credentials: a credentials file (:func:`write_credentials_file`): present its user and
            password, and accept only them; None: no authentication.
        zenoh_config: a zenoh configuration file this config is applied on top of, where the
            file does not set a key itself; None: zenoh's defaults.
    """

    mode: Mode = "peer"
    connect: tuple[str, ...] = ()
    listen: tuple[str, ...] = ()
    multicast_scouting: bool = False
    credentials: Path | None = None
    zenoh_config: Path | None = None

    def __post_init__(self) -> None:
        if self.mode not in _MODES:
            raise BusError(f"mode must be one of {_MODES}, not {self.mode!r}")
        for name in ("connect", "listen"):
            value = getattr(self, name)
            if isinstance(value, str):  # a bare string would become a tuple of characters
                raise BusError(f"{name} must be a tuple of endpoint strings, not the string "
                               f"{value!r}")
            endpoints = tuple(value)
            for endpoint in endpoints:
                if not isinstance(endpoint, str):
                    raise BusError(f"{name} endpoint must be a string, not {endpoint!r}")
            object.__setattr__(self, name, endpoints)
        for name in ("credentials", "zenoh_config"):
            value = getattr(self, name)
            if value is not None:
                if not isinstance(value, (str, Path)):
                    raise BusError(f"{name} must be a file path, not {type(value).__name__}")
                object.__setattr__(self, name, Path(value))
        self.to_zenoh()  # zenoh checks each endpoint's form; the files are read

    def to_zenoh(self) -> zenoh.Config:
        """A fresh ``zenoh.Config`` with these settings.

        Without ``zenoh_config``, only the keys below are set and everything else keeps zenoh's
        defaults, except that a peer with an empty ``listen`` listens on ``LOOPBACK_LISTEN`` (an
        ephemeral port on 127.0.0.1) rather than on every interface. With it, the file is the
        base and these keys are set only where it leaves them unset. With ``credentials``,
        ``transport/auth/usrpwd`` is set from the file, and ``GOSSIP_STRATEGY_KEY`` to
        :data:`GOSSIP_STRATEGY` unless the file sets it. The result holds the password: never
        log it.

        Raises:
            BusError: zenoh rejects a value (e.g. an endpoint without ``<protocol>/``), or a
                file is missing, unreadable, invalid or (credentials) not owner-only.
        """
        return self._zenoh_config()[0]

    def _zenoh_config(self) -> tuple[zenoh.Config, tuple[str, ...]]:
        """The zenoh config, and the keys for which ``zenoh_config`` replaced a value of
        this config (for :meth:`fusion.bus.session.Bus.open` to log)."""
        if self.zenoh_config is None:
            config = zenoh.Config()
            defaults = None
        else:
            config = _load_zenoh_config(self.zenoh_config)
            defaults = zenoh.Config()

        def file_sets(key: str) -> bool:
            return defaults is not None and config.get_json(key) != defaults.get_json(key)

        entries: list[tuple[str, Any]] = []
        replaced: list[str] = []
        mode: str = self.mode
        if file_sets("mode"):
            mode = json.loads(config.get_json("mode"))
            if mode != self.mode:
                replaced.append("mode")
        else:
            entries.append(("mode", self.mode))
        if file_sets("scouting/multicast/enabled"):
            if json.loads(config.get_json("scouting/multicast/enabled")) != \
                    self.multicast_scouting:
                replaced.append("scouting/multicast/enabled")
        else:
            entries.append(("scouting/multicast/enabled", self.multicast_scouting))
        if file_sets("connect/endpoints"):
            if self.connect:
                replaced.append("connect/endpoints")
        elif self.connect:
            entries.append(("connect/endpoints", list(self.connect)))
        if file_sets("listen/endpoints"):
            if self.listen:
                replaced.append("listen/endpoints")
        else:
            listen = list(self.listen)
            if not listen and mode == "peer":
                listen = [LOOPBACK_LISTEN]  # not zenoh's all-interfaces default
            if listen:
                entries.append(("listen/endpoints", listen))
        if self.credentials is not None and not file_sets(GOSSIP_STRATEGY_KEY):
            entries.append((GOSSIP_STRATEGY_KEY, GOSSIP_STRATEGY))
        # insert_json5 takes a JSON5 *text* (json.dumps of the value), not a Python object.
        for key, value in entries:
            try:
                config.insert_json5(key, json.dumps(value))
            except zenoh.ZError as exc:
                raise BusError(f"invalid zenoh setting {key}={value!r}: "
                               f"{zenoh_reason(exc)}") from exc
        if self.credentials is not None:
            if any(file_sets(key) for key in _USRPWD_KEYS):
                raise BusError(f"zenoh config file {self.zenoh_config} sets "
                               f"transport/auth/usrpwd and credentials {self.credentials} are "
                               f"given as well: use one of them")
            self._insert_credentials(config)
        return config, tuple(replaced)

    def _insert_credentials(self, config: zenoh.Config) -> None:
        """``transport/auth/usrpwd`` from the credentials file: present its user and password,
        and accept exactly them (the same file is the dictionary)."""
        assert self.credentials is not None
        credentials = read_credentials_file(self.credentials)
        usrpwd = {"user": credentials.user, "password": credentials.password,
                  "dictionary_file": str(self.credentials.absolute())}
        try:
            config.insert_json5("transport/auth/usrpwd", json.dumps(usrpwd))
        except zenoh.ZError as exc:  # the value holds the password: never in the message
            raise BusError(f"zenoh refused the credentials of {self.credentials}: "
                           f"{zenoh_reason(exc)}") from None


def _load_zenoh_config(path: Path) -> zenoh.Config:
    """The zenoh configuration in ``path``.

    Raises:
        BusError: missing, unreadable or invalid (one line naming the file, where in it, and
            what was expected), or holding a secret inline while not owner-only.
    """
    try:
        with open(path, "rb"):
            pass
    except OSError as exc:
        raise BusError(f"zenoh config file {path}: cannot read: {exc.strerror} (expected "
                       f"{ZENOH_CONFIG_WHAT})") from None
    try:
        config = zenoh.Config.from_file(str(path))
    except zenoh.ZError as exc:
        raise BusError(f"zenoh config file {path}: {_config_file_reason(exc)} (expected "
                       f"{ZENOH_CONFIG_WHAT})") from None
    if any(config.get_json(key) != "null" for key in _INLINE_SECRET_KEYS):
        try:
            require_owner_only(path, "zenoh config file holding a password or private key")
        except SecretFileError as exc:
            raise BusError(str(exc)) from None
    return config


def _config_file_reason(exc: BaseException) -> str:
    """Why zenoh refused a configuration file, as one line: serde's message and its line and
    column, or the JSON5 parser's position and expectation (never the file's text, which the
    parser quotes and which may hold a secret)."""
    text = str(exc)
    found = re.search(r'msg: "(.*?)", location: Some\(Location \{ line: (\d+), column: (\d+)',
                      text)
    if found:
        return f"{found.group(1)} (line {found.group(2)}, column {found.group(3)})"
    found = re.search(r"-->\s*(\d+):(\d+)", text)
    if found:
        expected = re.search(r"^\s*=\s*(.+?)(?:\s+at /\S+)?$", text, re.MULTILINE)
        what = expected.group(1).rstrip(".") if expected else "invalid syntax"
        return f"line {found.group(1)}, column {found.group(2)}: {what}"
    return zenoh_reason(exc)


def zenoh_reason(exc: BaseException) -> str:
    """A zenoh error as one short line: the message inside ``Json5Err(Message { msg: ... })``
    if any, without the Rust source location (`` at /...rs:NN.``) zenoh appends."""
    text = str(exc).strip()
    # zenoh's consistency check quotes the whole configuration, secrets included: never repeat it
    text = re.sub(r"Invalid configuration: \{.*\}", "Invalid configuration (inconsistent "
                  "settings, e.g. a usrpwd password without a user)", text, flags=re.DOTALL)
    found = re.search(r'msg: "(.*?)(?:"|\s+at /)', text)
    if found:
        text = found.group(1)
    text = text.split(" at /", 1)[0].strip()
    return text.splitlines()[0] if text else type(exc).__name__
