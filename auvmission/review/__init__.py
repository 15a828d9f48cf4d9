"""The dive that comes back: flown logs (.tlog, .BIN, navigation CSV) read into one
:class:`~.logs.FlownDive` (:mod:`.logs`), reviewed against the mission, the validator's
prediction and the feature space (:mod:`.analysis`), and reported as JSON and one
self-contained HTML page (:mod:`.report`)."""

from .logs import FlownDive, flown_track, is_flight_log, read_log

__all__ = ["FlownDive", "flown_track", "is_flight_log", "read_log"]
