"""The mission file (autopilot/runtime/mission_store.py): round trips, atomic replacement that a
failing disk cannot break (failures injected through the store's FileOps, and a real OS error),
and every kind of corrupt file read as no mission with one warning."""

from __future__ import annotations

import errno
import json
import logging
import math
import os

import pytest

from autopilot.runtime.mission_store import FileOps, MissionStore, StoredMission

NAN = math.nan
LOGGER = "autopilot.runtime.mission_store"


def items(n: int = 3) -> list[tuple]:
    return [(i, 6, 16, 0, 1, 0.5 * i, 2.0, -1.25, NAN, 473977418 + i, -85455939 - i,
             -10.0 - i, 0) for i in range(n)]


def same(a, b) -> bool:
    """Item lists equal, NaN equal to NaN."""
    def key(t):
        return tuple("nan" if isinstance(v, float) and math.isnan(v) else v for v in t)
    return [key(t) for t in a] == [key(t) for t in b]


def warnings(caplog) -> list[str]:
    return [r.getMessage() for r in caplog.records
            if r.name == LOGGER and r.levelno >= logging.WARNING]


# --- round trip ----------------------------------------------------------------------------
def test_round_trip(tmp_path, caplog):
    path = tmp_path / "mission.json"
    store = MissionStore(path)
    assert store.load() is None  # no file: no mission, silently
    assert store.save(items(5), 3, True)
    got = store.load()
    assert isinstance(got, StoredMission)
    assert same(got.items, items(5)) and (got.current, got.resume_pending) == (3, True)
    assert all(type(v) is float for t in got.items for v in (t[5], t[6], t[7], t[8], t[11]))
    assert all(type(v) is int for t in got.items for v in (t[0], t[9], t[10], t[12]))
    assert store.save([], 0, False)
    assert store.load() == StoredMission((), 0, False)
    assert warnings(caplog) == []
    assert not store.tmp.exists()


def test_the_file_is_strict_json_of_the_documented_format(tmp_path):
    path = tmp_path / "mission.json"
    MissionStore(path).save(items(2), 1, False)

    def no_constants(name):
        raise AssertionError(f"non-JSON constant {name}")
    doc = json.loads(path.read_text(), parse_constant=no_constants)
    assert doc["version"] == 1 and doc["current"] == 1 and doc["resume_pending"] is False
    assert len(doc["items"]) == 2 and all(len(it) == 13 for it in doc["items"])
    assert doc["items"][0][8] is None  # NaN param4


def test_float32_values_and_extremes_round_trip(tmp_path):
    store = MissionStore(tmp_path / "m.json")
    edge = [(0, 2, 65535, 255, 255, 3.4028234663852886e38, -1e-45, 0.1, -0.0,
             -(1 << 31), (1 << 31) - 1, 1e-38, 255)]
    assert store.save(edge, 0, False)
    got = store.load()
    assert got is not None and got.items == tuple(edge)
    assert math.copysign(1.0, got.items[0][8]) == -1.0


def test_save_refuses_items_it_could_not_load_back(tmp_path):
    path = tmp_path / "m.json"
    store = MissionStore(path)
    bad = [
        [(0, 6, 16, 0, 1, 0.0, 0.0, 0.0, 0.0, 1, 2, 3.0)],  # 12 fields
        [(1, 6, 16, 0, 1, 0.0, 0.0, 0.0, 0.0, 1, 2, 3.0, 0)],  # seq 1 at 0
        [(0, 6, 16, 0, 1, math.inf, 0.0, 0.0, 0.0, 1, 2, 3.0, 0)],
        [(0, 6, 16, 0, 1, 0.0, 0.0, 0.0, 0.0, 1.5, 2, 3.0, 0)],
        [(0, 256, 16, 0, 1, 0.0, 0.0, 0.0, 0.0, 1, 2, 3.0, 0)],
    ]
    for its in bad:
        with pytest.raises(ValueError):
            store.save(its, 0, False)
    with pytest.raises(ValueError):
        store.save(items(2), 2, False)
    assert not path.exists() and not store.tmp.exists()


# --- atomicity -----------------------------------------------------------------------------
class Failing(FileOps):
    """The real calls, but ``fail_at`` raises ``code`` (a write after ``partial`` bytes)."""

    def __init__(self, fail_at: str, code: int = errno.ENOSPC, partial: int = 0) -> None:
        self.fail_at, self.code, self.partial = fail_at, code, partial
        self.calls: list[str] = []

    def _maybe(self, name: str) -> None:
        self.calls.append(name)
        if name == self.fail_at:
            raise OSError(self.code, os.strerror(self.code))

    def open(self, path, flags, mode=0o644):
        self._maybe("open" if not flags & os.O_DIRECTORY else "open_dir")
        return super().open(path, flags, mode)

    def write(self, fd, data):
        if self.fail_at == "write" and self.partial:  # a short write, then the disk is full
            n = super().write(fd, data[:self.partial])
            self.partial = 0
            return n
        self._maybe("write")
        return super().write(fd, data)

    def fsync(self, fd):
        self._maybe("fsync")
        super().fsync(fd)

    def replace(self, src, dst):
        self._maybe("replace")
        super().replace(src, dst)


@pytest.mark.parametrize("fail_at, code, partial", [
    ("open", errno.ENOSPC, 0), ("write", errno.ENOSPC, 0), ("write", errno.EDQUOT, 17),
    ("fsync", errno.EIO, 0), ("replace", errno.EROFS, 0)])
def test_a_failing_write_leaves_the_old_file(tmp_path, caplog, fail_at, code, partial):
    path = tmp_path / "mission.json"
    MissionStore(path).save(items(4), 2, True)
    old = path.read_bytes()
    store = MissionStore(path, Failing(fail_at, code, partial))
    caplog.clear()
    assert store.save(items(9), 0, False) is False
    assert path.read_bytes() == old
    assert not store.tmp.exists()  # no half-written temporary left
    got = warnings(caplog)
    assert len(got) == 1 and str(path) in got[0] and errno.errorcode[code] in got[0]
    assert store.failures == 1 and errno.errorcode[code] in store.last_error
    loaded = MissionStore(path).load()
    assert loaded is not None and same(loaded.items, items(4)) and loaded.current == 2


def test_a_real_os_error_is_returned_not_raised(tmp_path, caplog):
    blocker = tmp_path / "not_a_dir"
    blocker.write_text("x")
    store = MissionStore(blocker / "mission.json")  # its "directory" is a file: ENOTDIR
    assert store.save(items(1), 0, False) is False
    got = warnings(caplog)
    assert len(got) == 1 and "ENOTDIR" in got[0]
    assert store.load() is None  # unreadable: no mission (with its warning)


def test_the_directory_is_synced_and_its_failure_does_not_undo_the_save(tmp_path, caplog):
    path = tmp_path / "mission.json"
    ops = Failing("never")
    assert MissionStore(path, ops).save(items(1), 0, False)
    assert ops.calls == ["open", "write", "fsync", "replace", "open_dir", "fsync"]
    caplog.clear()
    assert MissionStore(path, Failing("open_dir", errno.EIO)).save(items(2), 1, False)
    assert len(warnings(caplog)) == 1 and "power cut" in warnings(caplog)[0]
    got = MissionStore(path).load()
    assert got is not None and len(got.items) == 2


# --- corrupt files -----------------------------------------------------------------------------
GOOD_ITEM = [0, 6, 16, 0, 1, 0.0, 2.0, 0.0, None, 473977418, 85455939, -10.0, 0]


def _doc(**over) -> bytes:
    doc = {"version": 1, "current": 0, "resume_pending": False, "items": [GOOD_ITEM]}
    doc.update(over)
    return json.dumps({k: v for k, v in doc.items() if v is not ...}).encode()


def _item(**over) -> list:
    names = ["seq", "frame", "command", "current", "autocontinue", "param1", "param2",
             "param3", "param4", "x", "y", "z", "mission_type"]
    it = list(GOOD_ITEM)
    for k, v in over.items():
        it[names.index(k)] = v
    return it


CORRUPT = {
    "empty": b"",
    "truncated": _doc()[:-7],
    "not utf-8": b'{"version": 1, "items": ["\xff\xfe"]}',
    "not an object": b"[1, 2, 3]",
    "version 2": _doc(version=2),
    "version string": _doc(version="1"),
    "version float": _doc(version=1.0),
    "version bool": _doc(version=True),
    "no version": _doc(version=...),
    "unknown key": _doc(extra=1),
    "items not a list": _doc(items={"0": GOOD_ITEM}),
    "no items": _doc(items=...),
    "12 fields": _doc(items=[GOOD_ITEM[:12]]),
    "14 fields": _doc(items=[[*GOOD_ITEM, 0]]),
    "item not a list": _doc(items=[7]),
    "float in an int field": _doc(items=[_item(seq=0.0)]),
    "bool in an int field": _doc(items=[_item(frame=True)]),
    "string in a float field": _doc(items=[_item(param1="1")]),
    "int field beyond its range": _doc(items=[_item(frame=256)]),
    "x beyond int32": _doc(items=[_item(x=1 << 31)]),
    "float beyond float32": _doc(items=[_item(z=1e39)]),
    "seq out of order": _doc(items=[GOOD_ITEM, GOOD_ITEM]),
    "current beyond": _doc(current=1),
    "current negative": _doc(current=-1),
    "current float": _doc(current=0.0),
    "resume_pending not bool": _doc(resume_pending=0),
    "nested too deeply": b"[" * 100000 + b"]" * 100000,
    "huge integer": b'{"version": ' + b"9" * 5000 + b"}",
}
CORRUPT["NaN in an int field"] = _doc().replace(b"473977418", b"NaN")
CORRUPT["Infinity in a float field"] = _doc().replace(b"-10.0", b"Infinity")


@pytest.mark.parametrize("name", sorted(CORRUPT))
def test_a_corrupt_file_is_no_mission_and_one_warning(tmp_path, caplog, name):
    path = tmp_path / "mission.json"
    path.write_bytes(CORRUPT[name])
    store = MissionStore(path)
    assert store.load() is None
    got = warnings(caplog)
    assert len(got) == 1, got
    assert str(path) in got[0] and "corrupt" in got[0] and len(got[0]) < 400
    assert store.last_error and store.last_error in got[0]
    assert store.bad.read_bytes() == CORRUPT[name] and not path.exists()  # kept as .bad
    caplog.clear()
    assert store.load() is None and warnings(caplog) == []  # the next start: no file


def test_a_good_file_with_a_nan_token_in_a_float_field_loads(tmp_path):
    path = tmp_path / "mission.json"
    path.write_bytes(_doc().replace(b"null", b"NaN"))
    got = MissionStore(path).load()
    assert got is not None and math.isnan(got.items[0][8])


def test_an_unreadable_file_is_no_mission_and_stays(tmp_path, caplog):
    path = tmp_path / "mission.json"
    path.mkdir()  # a directory where the file should be: EISDIR
    assert MissionStore(path).load() is None
    got = warnings(caplog)
    assert len(got) == 1 and "EISDIR" in got[0] and path.is_dir()


# --- the origin the mission is placed on ----------------------------------------------------
def test_the_origin_is_stored_with_the_mission(tmp_path, caplog):
    """A restart mid-mission must place the mission where it was: the origin is kept in the
    file (optional: a file without it loads as before, origin None); a bad origin is a corrupt
    file (one warning, renamed .bad); save refuses one it could not load back."""
    path = tmp_path / "mission.json"
    store = MissionStore(path)
    assert store.save(items(2), 1, True, (59.001, 10.502, 3.5))
    assert store.load() == StoredMission(store.load().items, 1, True, (59.001, 10.502, 3.5))
    assert json.loads(path.read_text())["origin"] == [59.001, 10.502, 3.5]
    assert store.save(items(2), 1, True)
    assert "origin" not in json.loads(path.read_text()) and store.load().origin is None
    with pytest.raises(ValueError, match="out of range"):
        store.save(items(2), 1, True, (91.0, 0.0, 0.0))
    for bad in ([59.0, 10.5], [59.0, "x", 0.0], [59.0, 10.5, None], [95.0, 0.0, 0.0]):
        doc = json.loads(path.read_text())
        doc["origin"] = bad
        path.write_text(json.dumps(doc))
        caplog.clear()
        assert store.load() is None, bad
        assert len(warnings(caplog)) == 1 and "origin" in warnings(caplog)[0], bad
        assert store.save(items(2), 1, True)
