"""The zenoh options every process on the bus shares (``--zenoh-connect``, ``--zenoh-listen``,
``--zenoh-mode``, ``--zenoh-credentials``, ``--zenoh-config``) and the :class:`BusConfig` they
make."""

from __future__ import annotations

import argparse
from pathlib import Path

from fusion.bus.config import BusConfig


def zenoh_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--zenoh-connect", action="append", default=[], metavar="ENDPOINT",
                   help="zenoh endpoint to connect to, e.g. tcp/127.0.0.1:7447 (repeatable)")
    p.add_argument("--zenoh-listen", action="append", default=[], metavar="ENDPOINT",
                   help="zenoh endpoint to listen on (repeatable)")
    p.add_argument("--zenoh-mode", choices=["peer", "client"], default="peer")
    p.add_argument("--zenoh-credentials", type=Path, default=None, metavar="FILE",
                   help="zenoh user-password authentication: present the user and password in "
                        "FILE (one line user:password, mode 0600) and accept only them "
                        "(docs/security.md)")
    p.add_argument("--zenoh-config", type=Path, default=None, metavar="FILE",
                   help="a zenoh configuration file (JSON5, JSON or YAML: routers, TLS, access "
                        "control); the --zenoh-* options apply only where it does not set a "
                        "key itself")


def has_endpoint(args: argparse.Namespace) -> bool:
    """Whether ``--zenoh-connect``, ``--zenoh-listen`` or ``--zenoh-config`` (whose file may
    name the endpoints, e.g. a router's) was given."""
    return bool(args.zenoh_connect or args.zenoh_listen or args.zenoh_config is not None)


def bus_config(args: argparse.Namespace) -> BusConfig:
    """The :class:`BusConfig` of the zenoh options (:func:`zenoh_arguments`).

    Raises:
        BusError: a file given is missing, unreadable, invalid or (credentials) not owner-only.
    """
    return BusConfig(mode=args.zenoh_mode, connect=tuple(args.zenoh_connect),
                     listen=tuple(args.zenoh_listen), credentials=args.zenoh_credentials,
                     zenoh_config=args.zenoh_config)
