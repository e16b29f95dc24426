"""What the recorder keeps for a restarted fusion node: every scan and look for targets so far.

The recorder keeps them as they arrive, each key's in the order its one publisher put them
(the order the fusion node takes each key's in; the fused map does not depend on the order
across keys), from the moment they arrive: a restart holds the world in the round it happened
in, and that round's scans are to be there too. A fusion node
that restarts mid-run (``coopnav fusion --rejoin``) asks for them on ``coopnav/record/history``
(a zenoh query; the reply is :func:`history_payload`), applies the first of each key as many
as its join counted (:func:`fusion.bus.history.take_history`), and so has the map an uninterrupted
node has. :class:`History` is the store, safe to read from zenoh's threads while the recorder
adds to it.
"""

from __future__ import annotations

import json
import threading

from fusion.bus.history import HISTORY_KEY, is_history_key

__all__ = ["HISTORY_KEY", "History"]


class History:
    """The payloads of the scans and looks recorded so far, in the order recorded."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._items: list[tuple[str, bytes]] = []

    def __len__(self) -> int:
        with self._lock:
            return len(self._items)

    def add(self, key: str, data: bytes) -> None:
        """Keep a message if its key is a scan's or a look's (others are passed over)."""
        if is_history_key(key):
            with self._lock:
                self._items.append((key, bytes(data)))

    def payload(self) -> bytes:
        """``{"messages": [{"key": K, "payload": {...}}, ...]}`` of everything kept, the
        payloads as they came (JSON objects already)."""
        with self._lock:
            items = list(self._items)
        body = b",".join(b'{"key":' + json.dumps(key).encode() + b',"payload":' + data + b"}"
                         for key, data in items)
        return b'{"messages":[' + body + b"]}"
