"""The ``--connect`` URL, checked before anything is opened.

pymavlink's ``mavlink_connection`` takes almost any string: what it does not recognise it opens
as a serial port (``banana`` fails with pyserial's "could not open port", or "No module named
'serial'" without it), a string with a colon as a UDP socket, an existing file as a telemetry
log to replay. Here only the links a vehicle is reached by are accepted, each checked for what
it needs, and anything else is one line listing them.
"""

from __future__ import annotations

import os
import re
import stat

from ..core.errors import InputError, LinkError, MissingDependencyError

#: The network forms, ``PREFIX:HOST:PORT``: pymavlink's UDP and TCP links.
NETWORK = ("udpin", "udpout", "udp", "tcp", "tcpin")
#: Unix domain sockets (``uds:PATH``, ``unix:PATH``), which pymavlink connects to as to TCP.
LOCAL = ("uds", "unix")
#: The forms the one line of a bad URL lists.
FORMS = ("udpin:HOST:PORT (listen, e.g. udpin:0.0.0.0:14550), udpout:HOST:PORT, udp:HOST:PORT, "
         "tcp:HOST:PORT, tcpin:HOST:PORT, or a serial device such as /dev/ttyACM0 or COM3 "
         "(with --baud)")
#: A Windows serial port: COM3, or \\.\COM12 (the spelling ports above COM9 need).
_WINDOWS_PORT = re.compile(r"^(\\\\\.\\)?COM[0-9]+$", re.IGNORECASE)


def _bad(url: str, why: str) -> InputError:
    return InputError(f"--connect {url}: {why}; give {FORMS}")


def check_url(url: str, baud: int | None = None) -> tuple[str, str]:
    """``(kind, what to open)``: the kind of link ``url`` is (``"udp"``, ``"tcp"``, ``"local"``
    or ``"serial"``) and the URL as pymavlink takes it (its prefix in lower case: pymavlink
    would open ``TCP:host:port`` as UDP); or the error saying what is wrong with it: an
    :class:`~auvmission.core.errors.InputError` (exit 2) for a URL that is none of :data:`FORMS`, a
    :class:`~auvmission.core.errors.LinkError` (exit 5, a link problem, as no heartbeat is) for a
    serial device that is not there."""
    text = str(url).strip()
    if not text:
        raise _bad(url, "no link given")
    prefix, sep, rest = text.partition(":")
    prefix = prefix.lower()
    if sep and prefix in NETWORK:
        parts = rest.split(":")
        if len(parts) != 2 or not parts[0]:
            raise _bad(url, f"{prefix}: takes HOST:PORT (an IPv4 address or a host name, and a "
                            "port)")
        host, port = parts
        if not port.isdigit() or not 1 <= int(port) <= 65535:
            raise _bad(url, f"port {port!r} is not a number from 1 to 65535")
        return ("tcp" if prefix.startswith("tcp") else "udp"), f"{prefix}:{rest}"
    if sep and prefix in LOCAL:
        if not rest:
            raise _bad(url, f"{prefix}: takes the path of a socket")
        return "local", f"{prefix}:{rest}"
    if _WINDOWS_PORT.match(text):
        if os.name != "nt":
            raise _bad(url, f"{text} is a Windows serial port; on this system a serial device "
                            "is a path such as /dev/ttyACM0 or /dev/ttyUSB0")
        _check_baud(url, baud)
        _require_pyserial()
        return "serial", text
    if text.startswith(("/", "./", "../")):
        if "," in text and not os.path.exists(text):
            raise _bad(url, "give the baud rate with --baud, not after a comma")
        path = text
        if not os.path.exists(path):
            raise LinkError(f"--connect {url}: no such serial device: check that the vehicle (or "
                            "its USB adapter) is plugged in and the device name (the ports are "
                            "in /dev/serial/by-id/ on Linux, /dev/cu.* on macOS)")
        mode = os.stat(path).st_mode
        if not stat.S_ISCHR(mode):
            what = "a folder" if stat.S_ISDIR(mode) else "a file"
            raise _bad(url, f"is {what}, not a serial device")
        _check_baud(url, baud)
        _require_pyserial()
        return "serial", text
    if sep and rest.isdigit():  # HOST:PORT, which pymavlink reads as UDP in some direction
        raise _bad(url, f"say which kind of link: udpin:{text} to listen, udpout:{text} to "
                        f"send, tcp:{text} to connect")
    if sep and len(prefix) > 1:  # not C:\..., a Windows path
        raise _bad(url, f"unknown kind of link {prefix}:")
    raise _bad(url, "not a link nor a serial device")


def _check_baud(url, baud):
    if baud is not None and not (isinstance(baud, int) and baud > 0):
        raise InputError(f"--baud {baud}: give the serial link's baud rate, a positive number "
                         f"such as 115200 or 57600 (for --connect {url})")


def _require_pyserial():
    try:
        import serial  # noqa: F401  (pyserial: what pymavlink opens a serial device with)
    except ImportError:
        raise MissingDependencyError("a serial link needs pyserial: pip install pyserial") \
            from None
