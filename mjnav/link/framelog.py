"""A capture of a link end: every frame it sent and every frame it accepted, as JSON lines
``{"t": monotonic s, "dir": "tx" | "rx", "type": name, "seq": n, "payload": hex}`` (the payload
is the header and body, without CRC and FEC), so the two ends' captures can be compared
frame by frame (``plant.serial.frame_log``, ``mjnav vehicle-sim --frame-log``)."""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import IO

from mjnav.link import protocol as p


class FrameLog:
    def __init__(self, path: str | Path | None) -> None:
        self._f: IO[str] | None = open(path, "a", buffering=1) if path else None  # noqa: SIM115

    def tx(self, msg: p.Message) -> None:
        self._write("tx", msg)

    def rx(self, msg: p.Message) -> None:
        self._write("rx", msg)

    def _write(self, way: str, msg: p.Message) -> None:
        if self._f is None:
            return
        line = {
            "t": time.monotonic(),
            "dir": way,
            "type": type(msg).__name__,
            "seq": msg.seq,
            "payload": p.encode_payload(msg).hex(),
        }
        self._f.write(json.dumps(line) + "\n")

    def close(self) -> None:
        if self._f is not None:
            self._f.close()
            self._f = None


def read_frame_log(path: str | Path) -> list[dict]:
    """The lines of a capture (a last line cut short by a crash is left out)."""
    out = []
    for line in Path(path).read_text().splitlines():
        try:
            out.append(json.loads(line))
        except ValueError:
            continue
    return out
