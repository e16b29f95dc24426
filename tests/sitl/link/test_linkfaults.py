"""The faults of a link, datagram by datagram (the pure core of ``coopnav linkproxy``)."""

from __future__ import annotations

import pytest

from vehicles.mavlink import Codec, mavlink
from sitl.link.faults import (MAVLINK2_HEADER_LEN, REORDER_HOLD_S, LinkFaults, LinkFaultsError,
                              corrupted, directions)


def _through(faults: LinkFaults, datagrams: list[bytes], seed: int = 0, t_s: float = 0.0
             ) -> list[bytes]:
    a, _ = directions(faults, seed)
    for i, data in enumerate(datagrams):
        a.receive(data, t_s + 0.01 * i)
    return a.release(1e9)


def _datagrams(n: int) -> list[bytes]:
    return [f"datagram {i:04d}".encode() for i in range(n)]


def test_a_link_without_faults_passes_everything_in_order():
    sent = _datagrams(50)
    assert _through(LinkFaults(), sent) == sent


def test_loss_one_drops_everything_and_dup_one_doubles_everything():
    sent = _datagrams(20)
    assert _through(LinkFaults(loss=1.0), sent) == []
    assert _through(LinkFaults(dup=1.0), sent) == [d for d in sent for _ in (0, 1)]


def test_the_delay_holds_each_datagram_and_a_reordered_one_is_overtaken():
    a, _ = directions(LinkFaults(delay_s=0.2), 0)
    a.receive(b"x", 1.0)
    assert a.release(1.19) == [] and a.release(1.2) == [b"x"]
    sent = _datagrams(100)  # 10 ms apart: a datagram held back 250 ms is overtaken by 25
    got = _through(LinkFaults(reorder=0.5), sent)
    assert sorted(got) == sent and got != sent
    held = [d for d in sent if got.index(d) > sent.index(d)]
    assert held and all(got.index(d) - sent.index(d) <= REORDER_HOLD_S / 0.01 for d in held)


def test_a_corrupted_frame_is_one_bad_datagram_at_the_receiver():
    sender, receiver = Codec(2, 1), Codec(255, 190)
    frame = sender.encode(mavlink.MAVLink_heartbeat_message(10, 3, 0, 0, 0, 3))
    for where in (0.0, 0.3, 0.99):
        for bit in (0.0, 0.5, 0.99):
            bad = corrupted(frame, where, bit)
            diff = [i for i, (x, y) in enumerate(zip(frame, bad)) if x != y]
            assert len(bad) == len(frame) and len(diff) == 1 and diff[0] >= MAVLINK2_HEADER_LEN
            before = receiver.bad_data
            assert receiver.decode(bad) == [] and receiver.bad_data == before + 1
    assert receiver.decode(frame)[0].get_type() == "HEARTBEAT"


def test_the_same_seed_gives_the_same_fates_and_another_seed_others():
    sent = _datagrams(200)
    faults = LinkFaults(loss=0.3, dup=0.1, corrupt=0.1)
    assert _through(faults, sent, seed=7) == _through(faults, sent, seed=7)
    assert _through(faults, sent, seed=7) != _through(faults, sent, seed=8)
    a, b = directions(faults, 7)
    for data in sent:
        a.receive(data, 0.0)
        b.receive(data, 0.0)
    assert a.release(1.0) != b.release(1.0)  # each direction draws its own


def test_on_periodic_traffic_a_slots_losses_are_independent():
    # a heartbeat among 12 datagrams a second: the runs of its losses are those of chance
    a, _ = directions(LinkFaults(loss=0.3), 0)
    longest = run = lost_slots = 0
    periods = 3000
    for k in range(periods):
        for j in range(12):
            before = a.counts.lost
            a.receive(b"x", float(k))
            if j == 1:
                hit = a.counts.lost > before
                lost_slots += hit
                run = run + 1 if hit else 0
                longest = max(longest, run)
    assert 0.27 < lost_slots / periods < 0.33
    assert longest < 10  # 0.3 ** 10 is 6e-6: chance gives about 7 in 3,000


@pytest.mark.parametrize("bad", [dict(loss=1.5), dict(dup=-0.1), dict(delay_s=-1.0),
                                 dict(corrupt=float("nan")), dict(delay_s=float("inf"))])
def test_a_fault_out_of_its_range_is_refused_naming_it(bad):
    with pytest.raises(LinkFaultsError, match=next(iter(bad)).split("_")[0]):
        LinkFaults(**bad)
