"""Write the trimmed copies of the Duxbury BlueROV2 flight logs kept in this folder (README.md).

    .venv/bin/python tests/data/flights/trim_logs.py ../shared/data/flights/duxbury_bluerov2

* ``flight_trimmed.tlog``: the messages of ``flight.tlog`` whose type is in ``TLOG_KEEP``, each
  with its own 8-byte timestamp and its raw bytes as received (pymavlink's ``get_msgbuf``), in
  the original order: still a telemetry log.
* ``flight_trimmed.BIN.gz``: the messages of ``flight.BIN.gz`` whose type is in
  ``DATAFLASH_KEEP`` (the format messages included), copied byte for byte in the original order,
  then gzipped.
* ``track_1hz.csv``: the header of ``track.csv`` and every fourth row (4 Hz -> 1 Hz).
* ``mission_flown.waypoints``: copied as it is.
"""

from __future__ import annotations

import gzip
import shutil
import struct
import sys
from pathlib import Path

from pymavlink import mavutil

HERE = Path(__file__).resolve().parent
TLOG_KEEP = {"HEARTBEAT", "GLOBAL_POSITION_INT", "MISSION_ITEM_REACHED", "STATUSTEXT",
             "CAMERA_FEEDBACK", "BATTERY_STATUS", "MISSION_COUNT", "MISSION_ITEM_INT",
             "HOME_POSITION"}
DATAFLASH_KEEP = {"FMT", "FMTU", "UNIT", "MULT", "MODE", "EV", "POS", "CMD", "MSG", "CAM", "ORGN"}
FMT_ID, FMT_LENGTH = 0x80, 89


def trim_tlog(src: Path, dst: Path) -> int:
    conn = mavutil.mavlink_connection(str(src))
    n = 0
    with open(dst, "wb") as out:
        while True:
            msg = conn.recv_msg()
            if msg is None:
                break
            if msg.get_type() not in TLOG_KEEP:
                continue
            out.write(struct.pack(">Q", round(msg._timestamp * 1e6)) + msg.get_msgbuf())
            n += 1
    conn.close()
    return n


def trim_dataflash(raw: bytes) -> tuple[bytes, int]:
    """Keep the messages of ``raw`` (an uncompressed dataflash log) whose type is kept."""
    lengths, names = {FMT_ID: FMT_LENGTH}, {FMT_ID: "FMT"}
    out, at, n = bytearray(), 0, 0
    while at + 3 <= len(raw):
        if raw[at] != 0xA3 or raw[at + 1] != 0x95:
            raise ValueError(f"no message header at byte {at}")
        kind = raw[at + 2]
        if kind not in lengths:
            raise ValueError(f"message type {kind} at byte {at} has no FMT before it")
        size = lengths[kind]
        body = raw[at:at + size]
        if len(body) < size:
            break  # a message cut short at the end
        if kind == FMT_ID:
            t, length = body[3], body[4]
            lengths[t] = length
            names[t] = body[5:9].rstrip(b"\x00").decode("ascii")
        if names[kind] in DATAFLASH_KEEP:
            out += body
            n += 1
        at += size
    return bytes(out), n


def main(folder: str) -> None:
    src = Path(folder)
    print("tlog:", trim_tlog(src / "flight.tlog", HERE / "flight_trimmed.tlog"), "messages")
    with gzip.open(src / "flight.BIN.gz", "rb") as fh:
        kept, n = trim_dataflash(fh.read())
    with gzip.GzipFile(HERE / "flight_trimmed.BIN.gz", "wb", compresslevel=9, mtime=0) as fh:
        fh.write(kept)
    print("dataflash:", n, "messages")
    lines = (src / "track.csv").read_text().splitlines()
    (HERE / "track_1hz.csv").write_text("\n".join([lines[0]] + lines[1::4]) + "\n")
    shutil.copyfile(src / "mission_flown.waypoints", HERE / "mission_flown.waypoints")


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else str(HERE.parents[3] / "shared" / "data" /
                                                     "flights" / "duxbury_bluerov2"))
