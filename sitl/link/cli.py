"""The ``coopnav linkproxy`` subcommand, and the link-fault options ``coopnav run`` shares.

    coopnav linkproxy --listen CONN --to CONN [--loss P] [--dup P] [--reorder P] [--delay MS]
                      [--corrupt P] [--seed N] [--clock lockstep --name N --streams UP,DOWN ...]
"""

from __future__ import annotations

import argparse

from vehicles.cliargs import UsageError, milliseconds, probability
from fusion.bus.options import bus_config, zenoh_arguments
from fusion.clock.options import lockstep
from sitl.link.faults import LinkFaults


def add_commands(sub: argparse._SubParsersAction) -> None:
    _add_linkproxy(sub)


def fault_arguments(p: argparse.ArgumentParser, prefix: str, what: str) -> None:
    """The faults of a link: ``PREFIXloss`` and the others (``what`` heads their help)."""
    p.add_argument(f"{prefix}loss", type=probability, default=0.0, metavar="P",
                   help=f"{what}the probability that a datagram is lost (0)")
    p.add_argument(f"{prefix}dup", type=probability, default=0.0, metavar="P",
                   help="the probability that a datagram arrives twice (0)")
    p.add_argument(f"{prefix}reorder", type=probability, default=0.0, metavar="P",
                   help="the probability that a datagram is held back 250 ms, so that later "
                        "ones overtake it (0)")
    p.add_argument(f"{prefix}delay", type=milliseconds, default=0.0, metavar="MS",
                   help="latency added to every datagram, in (simulated) milliseconds (0)")
    p.add_argument(f"{prefix}corrupt", type=probability, default=0.0, metavar="P",
                   help="the probability that a bit of a datagram is flipped (0)")
    p.add_argument(f"{prefix}seed", type=int, default=0, metavar="N",
                   help="seed of the faults' draws (0): the same seed, the same faults")


def faults_of(args: argparse.Namespace, prefix: str) -> LinkFaults:
    """The :class:`LinkFaults` of the options :func:`fault_arguments` added with ``prefix``."""
    get = lambda name: getattr(args, f"{prefix}{name}")  # noqa: E731
    return LinkFaults(loss=get("loss"), dup=get("dup"), reorder=get("reorder"),
                      delay_s=get("delay") / 1000.0, corrupt=get("corrupt"))


def _add_linkproxy(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("linkproxy", help="a MAVLink datagram proxy with loss, duplication, "
                                         "reordering, delay and corruption")
    p.add_argument("--listen", required=True, metavar="CONN",
                   help="one side: a pymavlink UDP connection string, e.g. "
                        "udpin:127.0.0.1:14560 (listen, answer the last sender)")
    p.add_argument("--to", required=True, metavar="CONN",
                   help="the other side, e.g. udpout:127.0.0.1:14550 (send there)")
    fault_arguments(p, "--", "each way: ")
    p.add_argument("--clock", choices=["wall", "lockstep"], default="wall",
                   help="wall: delays in wall time (default); lockstep: a participant of "
                        "coopnav run's lockstep clock, delays in simulated time")
    p.add_argument("--name", default="linkproxy",
                   help="on the lockstep clock, the participant's name (linkproxy)")
    p.add_argument("--streams", default=None, metavar="UP,DOWN",
                   help="on the lockstep clock, the streams the --listen side and the --to "
                        "side send on, e.g. mavlink/ugv/up,mavlink/ugv/down; the proxy passes "
                        "them on as UP/proxied and DOWN/proxied")
    zenoh_arguments(p)
    p.set_defaults(handler=_run_linkproxy, process=True, speedup=1.0)


def _run_linkproxy(args: argparse.Namespace) -> int:
    from sitl.link.proxy import LinkProxyError, ProxyOptions, run_linkproxy

    on_lockstep = lockstep(args)
    streams = ("", "")
    if on_lockstep:
        parts = tuple(args.streams.split(",")) if args.streams else ()
        if len(parts) != 2 or not all(parts):
            raise UsageError("linkproxy --clock lockstep: give --streams UP,DOWN (two stream "
                             "names separated by a comma)")
        streams = parts
    try:
        return run_linkproxy(ProxyOptions(args.listen, args.to, faults_of(args, ""), args.seed,
                                          on_lockstep, args.name, streams,
                                          bus_config(args) if on_lockstep else None))
    except LinkProxyError as exc:
        raise UsageError(str(exc)) from None
