"""``evaluate --resume`` with a tasks.json it cannot resume from: one line naming the file (and
the record), exit code 2, no traceback, and the file left as it was. The journal is checked as a
whole when it is opened, so every malformed record is refused before any task runs."""

from __future__ import annotations

import copy
import json

import pytest
from cli_helpers import CROP, assert_clean_error, run

from auvmission.core.errors import InputError
from auvmission.evaluate.journal import KIND, Journal
from auvmission.evaluate.records import BaselineRecord, RunRecord, TransectRecord

RUN = RunRecord(planner="rrt", run=0, seed=7, iterations_limit=10, ok=True,
                status="iteration_limit", metrics={"m_k": 13.3, "m_c": 1.0, "m_h": None},
                iterations=10, wall_s=0.5, restart_m_k=[13.3],
                waypoints=[[356767.4, 4679319.1], [356759.9, 4679300.5]]).to_dict()
BASE = BaselineRecord(seed=3, n_requested=1, ok=True, wall_s=0.1, transects=[
    TransectRecord(metrics={"m_k": 15.6}, waypoints=[[0.0, 0.0], [300.0, 0.0]])]).to_dict()
FAILED = RunRecord(planner="rrt", run=1, seed=8, ok=False, error="boom").to_dict()


def journal(*records):
    return {"kind": KIND, "tasks": {f"abcdef0123456789:{{\"run\":{i}}}": r
                                    for i, r in enumerate(records)}}


def changed(rec, **kw):
    r = copy.deepcopy(rec)
    for k, v in kw.items():
        if v is KeyError:
            r.pop(k)
        else:
            r[k] = v
    return r


# (id, journal content (an object written as JSON; str as it is), message fragments)
CASES = [
    ("list", [RUN], ["holds a list, not an object"]),
    ("number", 3, ["holds a number"]),
    ("empty", "", ["not a task record of an evaluation"]),
    ("truncated", json.dumps(journal(RUN))[:-5], ["not a task record of an evaluation"]),
    ("other-kind", {"kind": "auvmission-evaluation", "tasks": {}},
     ["kind 'auvmission-evaluation'"]),
    ("tasks-list", {"kind": KIND, "tasks": [RUN]}, ["'tasks' is a list, not an object"]),
    ("tasks-missing", {"kind": KIND}, ["'tasks' is missing"]),
    ("record-string", journal(RUN, "done"), ["task record 2 of 2", "it is a string"]),
    ("record-null", journal(None), ["task record 1 of 1", "it is null"]),
    ("ok-string", journal(changed(RUN, ok="yes")), ["'ok' is a string"]),
    ("no-planner", journal(changed(RUN, planner=KeyError)), ["has no 'planner'"]),
    ("no-seed", journal(changed(RUN, seed=KeyError)), ["has no 'seed'"]),
    ("run-string", journal(RUN, changed(RUN, run="0")),
     ["task record 2 of 2", "'run' is a string, not an integer"]),
    ("run-boolean", journal(changed(RUN, run=True)), ["'run' is a boolean"]),
    ("metrics-list", journal(changed(RUN, metrics=[1, 2])), ["'metrics' is a list"]),
    ("metrics-null", journal(changed(RUN, metrics=None)), ["'metrics' is null"]),
    ("metrics-string-value", journal(changed(RUN, metrics={"m_k": "13"})),
     ["'metrics' holds something else than numbers"]),
    ("waypoints-strings", journal(changed(RUN, waypoints=[["a", "b"]])),
     ["'waypoints' is not a list of [x, y] numbers"]),
    ("waypoints-flat", journal(changed(RUN, waypoints=[1.0, 2.0])), ["'waypoints'"]),
    ("transects-object", journal(changed(BASE, transects={})), ["'transects' is an object"]),
    ("transect-without-waypoints",
     journal(changed(BASE, transects=[{"metrics": {"m_k": 1.0}}])),
     ["transects[0] has no 'waypoints'"]),
    ("transect-number", journal(changed(BASE, transects=[5])), ["transects[0] is a number"]),
]


def write(path, content):
    path.write_text(content if isinstance(content, str) else json.dumps(content))
    return path


@pytest.mark.parametrize("content, fragments", [pytest.param(c, f, id=i) for i, c, f in CASES])
def test_a_journal_that_cannot_be_resumed_is_refused_in_one_line(tmp_path, content, fragments):
    path = write(tmp_path / "tasks.json", content)
    with pytest.raises(InputError) as info:
        Journal(path, resume=True)
    msg = str(info.value)
    assert msg.startswith(f"{path}: ") and "\n" not in msg, msg
    assert "--resume" in msg
    for f in fragments:
        assert f in msg, msg


def test_a_good_journal_resumes_and_failed_records_are_not_read(tmp_path):
    # a failed task is run again, so its record is not checked beyond being an object
    path = write(tmp_path / "tasks.json", journal(RUN, BASE, FAILED, changed(FAILED, seed="x")))
    j = Journal(path, resume=True)
    keys = list(j.entries)
    assert j.finished(keys[0]).waypoints == RUN["waypoints"]
    assert j.finished(keys[1]).transects[0].metrics == {"m_k": 15.6}
    assert j.finished(keys[2]) is None and j.finished(keys[3]) is None
    assert j.resumed == 2


ARGS = ["--planners", "rrt", "--runs", "1", "--iterations", "10", "--restarts", "1",
        "--transects", "2", "--jobs", "1", "--no-figures"]


@pytest.mark.parametrize("content, fragments", [
    pytest.param([RUN], ["holds a list, not an object"], id="list"),
    pytest.param(journal(RUN, changed(RUN, waypoints="none")),
                 ["task record 2 of 2", "'waypoints' is a string", "delete that record"],
                 id="malformed-record"),
])
def test_evaluate_resume_refuses_a_bad_journal(tmp_path, content, fragments):
    out = tmp_path / "res"
    out.mkdir()
    path = write(out / "tasks.json", content)
    before = path.read_text()
    res = run("evaluate", CROP, "--budget", 300, *ARGS, "-o", out, "--resume")
    assert_clean_error(res, str(path), *fragments)
    assert path.read_text() == before  # not rewritten
    assert sorted(p.name for p in out.iterdir()) == ["tasks.json"]
