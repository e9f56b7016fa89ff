"""The stage file: what a technician writes, and the one-line errors for what they get wrong."""

from __future__ import annotations

import stat
from pathlib import Path

import pytest

from ccr.targets.ev3 import player
from ccr.targets.stage.config import (
    OSC_DEFAULT_ADDRESSES,
    StageFileError,
    load_stage,
    new_key,
    parse_address,
    write_stage,
)

FULL = '''\
key = "show.key"

[robots.Lamp]
address = "192.168.1.21:5005"

[robots.Chair]
address = "[fe80::1]:5005"

[osc]
listen = "0.0.0.0:53100"
[osc.addresses]
go = "/qlab/go"
[osc.send]
targets = ["192.168.1.10:53000"]

[safety]
lost_robot = "hold-at-barrier"

[live]
url = "http://127.0.0.1:8765"
record = "run.mcap"
'''


def _stage(tmp_path: Path, text: str) -> Path:
    new_key(tmp_path / "show.key")
    path = tmp_path / "stage.toml"
    path.write_text(text, encoding="utf-8")
    return path


def test_a_full_stage_file(tmp_path: Path) -> None:
    stage = load_stage(_stage(tmp_path, FULL))
    assert stage.key == player.read_key(str(tmp_path / "show.key"))
    assert {n: r.address for n, r in stage.robots.items()} == {"Lamp": "192.168.1.21:5005", "Chair": "fe80::1:5005"}
    assert stage.robots["Chair"].host == "fe80::1"
    assert stage.osc is not None and stage.osc.listen == ("0.0.0.0", 53100)
    assert stage.osc.addresses == {**OSC_DEFAULT_ADDRESSES, "go": "/qlab/go"}
    assert stage.osc.send_targets == (("192.168.1.10", 53000),)
    assert stage.lost_robot == "hold-at-barrier"
    assert stage.live.url == "http://127.0.0.1:8765" and stage.live.record == tmp_path / "run.mcap"


def test_defaults_of_a_minimal_stage_file(tmp_path: Path) -> None:
    stage = load_stage(_stage(tmp_path, 'key = "show.key"\n[robots.A]\naddress = "127.0.0.1:5000"\n'))
    assert stage.osc is None and stage.lost_robot == "stop-all" and stage.live.url is None
    assert stage.silence == 0.3 and stage.late_margin == 15.0


def test_written_stage_files_read_back(tmp_path: Path) -> None:
    key = new_key(tmp_path / "show.key")
    write_stage(tmp_path / "s.toml", key, {"A": ("127.0.0.1", 5001), "B": ("::1", 5002)}, "hold-at-barrier",
                ("127.0.0.1", 9000), silence=1.5, late_margin=4.5)
    stage = load_stage(tmp_path / "s.toml")
    assert {n: (r.host, r.port) for n, r in stage.robots.items()} == {"A": ("127.0.0.1", 5001), "B": ("::1", 5002)}
    assert stage.lost_robot == "hold-at-barrier" and stage.silence == 1.5 and stage.late_margin == 4.5
    assert stage.osc is not None and stage.osc.listen == ("127.0.0.1", 9000)


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ('key = "show.key"\n[robots.Lamp]\nadress = "h:1"\n', "stage.toml:3: robots.Lamp.adress: unknown key"),
        ('key = "show.key"\n[robots.Lamp]\naddress = "h"\n', 'stage.toml:3: robots.Lamp.address: expected "host:port"'),
        ('key = "show.key"\n[robots.Lamp]\naddress = "h:99999"\n', "robots.Lamp.address: the port must be"),
        ('key = "show.key"\n[robots.A]\naddress = "h:1"\n[robots.B]\naddress = "h:1"\n',
         "stage.toml:5: robots.B.address: is also the address of A"),
        ('key = "show.key"\n[robots.Lamp]\n', "stage.toml:2: robots.Lamp: has no address"),
        ('key = "show.key"\n', "robots: no robots"),
        ('[robots.A]\naddress = "h:1"\n', "no key file"),
        ('key = "other.key"\n[robots.A]\naddress = "h:1"\n', "stage.toml:1: key: the key file"),
        ('key = "show.key"\n[robots.A]\naddress = "h:1"\n[safety]\nlost_robot = "panic"\n',
         'stage.toml:5: safety.lost_robot: must be "stop-all" or "hold-at-barrier"'),
        ('key = "show.key"\n[robots.A]\naddress = "h:1"\n[osc]\n', "stage.toml:4: osc: has no listen address"),
        ('key = "show.key"\n[robots.A]\naddress = "h:1"\n[safety]\nsilence = 0.01\n',
         "stage.toml:5: safety.silence: must be a number of seconds from 0.1 to 10"),
        ('key = "show.key"\n[robots.A]\naddress = "h:1"\n[safety]\nsilence = "long"\n', "safety.silence: must be"),
        ('key = "show.key"\n[robots.A]\naddress = "h:1"\n[safety]\nlate_margin = 0.5\n',
         "stage.toml:5: safety.late_margin: must be a number of seconds from 1 to 3600 (default 15)"),
        ('key = "show.key"\n[robots.A]\naddress = "h:1"\n[safety]\nlate_margin = true\n', "safety.late_margin: must be"),
        ('key = "show.key"\n[robots.A]\naddress = "h:1"\n[osc]\nlisten = "h:2"\n[osc.addresses]\ngo = "go"\n',
         "stage.toml:7: osc.addresses.go: an OSC address starts with /"),
        ('key = "show.key"\nsafety = 3\n[robots.A]\naddress = "h:1"\n', "stage.toml:2: safety: must be a table"),
        # TOML: a key after a table header belongs to that table.
        ('key = "show.key"\n[robots.A]\naddress = "h:1"\nsafety = 3\n', "stage.toml:4: robots.A.safety: unknown key"),
        ('key = "show.key"\n[robots.A]\naddress = "h:1"\n[osc]\nlisten = "h:2"\n[osc.addresses]\n'
         'go = "/x"\nstop = "/x"\n', "/x is given to two commands"),
        ('key = "show.key"\n[robots.A\naddress = "h:1"\n', "stage.toml:2:"),
        ('key = "show.key"\nrobot = 1\n', "stage.toml:2: robot: unknown key"),
    ],
)
def test_errors_name_the_line_and_the_key(tmp_path: Path, text: str, expected: str) -> None:
    path = _stage(tmp_path, text)
    with pytest.raises(StageFileError) as caught:
        load_stage(path)
    message = str(caught.value)
    assert expected in message.replace(str(tmp_path) + "/", "")
    assert "\n" not in message


def test_missing_and_unreadable_files(tmp_path: Path) -> None:
    with pytest.raises(StageFileError, match="does not exist"):
        load_stage(tmp_path / "nope.toml")
    with pytest.raises(StageFileError, match="is a folder"):
        load_stage(tmp_path)
    (tmp_path / "bin.toml").write_bytes(b"\xff\xfe\x00")
    with pytest.raises(StageFileError, match="not a text file"):
        load_stage(tmp_path / "bin.toml")


def test_short_key_is_refused(tmp_path: Path) -> None:
    path = _stage(tmp_path, 'key = "short.key"\n[robots.A]\naddress = "h:1"\n')
    (tmp_path / "short.key").write_text("abc\n")
    with pytest.raises(StageFileError, match=r"stage\.toml:1: key: .*3 bytes"):
        load_stage(path)


def test_new_key_is_private_random_and_never_overwritten(tmp_path: Path) -> None:
    first = new_key(tmp_path / "a.key")
    assert stat.S_IMODE(first.stat().st_mode) == 0o600
    new_key(tmp_path / "b.key")
    a, b = player.read_key(str(tmp_path / "a.key")), player.read_key(str(tmp_path / "b.key"))
    assert a != b and len(a) >= 32
    before = first.read_bytes()
    with pytest.raises(StageFileError, match="already exists"):
        new_key(first)
    assert first.read_bytes() == before


@pytest.mark.parametrize(("text", "expected"), [("h:1", ("h", 1)), ("[::1]:80", ("::1", 80)), ("a.b:65535", ("a.b", 65535))])
def test_parse_address(text: str, expected: tuple[str, int]) -> None:
    assert parse_address(text) == expected
