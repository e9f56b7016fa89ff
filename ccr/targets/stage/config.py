"""The stage file (TOML): where the robots are, the show key, show control and the safety policy.

::

    key = "show.key"                  # random bytes (ccr run --new-key), relative to this file

    [robots.Lamp]
    address = "192.168.1.21:5005"     # where the brick's ccr_player.py --listen waits

    [osc]
    listen = "0.0.0.0:53100"          # show control (QLab network cues) sends here
    [osc.addresses]                   # optional: what a cue sends (these are the defaults)
    go = "/ccr/go"
    stop = "/ccr/stop"
    estop = "/ccr/estop"
    from_barrier = "/ccr/from-barrier"
    [osc.send]
    targets = ["192.168.1.10:53000"]  # events go out here (lighting, sound)

    [safety]
    lost_robot = "stop-all"           # or "hold-at-barrier"
    silence = 0.3                     # optional: s without a word from a robot before it is lost

    [live]
    url = "http://127.0.0.1:8765"     # optional: ccr view's live stream
    record = "run.mcap"               # optional: planned-against-actual recording

Every problem is one :class:`StageFileError` naming the file, the line and the key, and saying what
to write instead; :func:`load_stage` never lets a parser's exception through.
"""

from __future__ import annotations

import os
import re
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover -- Python 3.10 has no tomllib; tomli is the same parser
    import tomli as tomllib

from ccr.targets.ev3 import player

__all__ = [
    "DEFAULT_LATE_MARGIN",
    "DEFAULT_SILENCE",
    "LOST_ROBOT_POLICIES",
    "OSC_DEFAULT_ADDRESSES",
    "LiveConfig",
    "OscConfig",
    "RobotConfig",
    "StageConfig",
    "StageFileError",
    "load_stage",
    "new_key",
    "parse_address",
    "read_key",
    "write_stage",
]

LOST_ROBOT_POLICIES = ("stop-all", "hold-at-barrier")
#: The protocol's silence limit (s): a robot that sends nothing valid for this long is lost.
DEFAULT_SILENCE = 0.3
#: ``[safety] silence`` may lie here (s): never below a heartbeat; a larger one only for a
#: simulated stage on a busy computer, where a player process may be starved for a moment.
SILENCE_RANGE = (0.1, 10.0)
#: How long (s) past its plan a robot may be before the conductor gives up on it (``[safety]
#: late_margin``): past the latest planned arrival at a barrier it has not reached, or past its
#: planned end without its ``done``.  15 s is more than a healthy robot can be late: the player
#: itself gives up settling on a mark after 2 x 4 s (``settle_hold_timeout``) and moves on, and
#: the lateness of one stretch resets at every release; a robot later than that is stuck (a wheel
#: blocked, a motor unplugged) while its player goes on talking, and would hold the show forever.
DEFAULT_LATE_MARGIN = 15.0
LATE_MARGIN_RANGE = (1.0, 3600.0)
#: The OSC addresses show control sends unless the stage file names others.
OSC_DEFAULT_ADDRESSES = {
    "go": "/ccr/go",
    "stop": "/ccr/stop",
    "estop": "/ccr/estop",
    "from_barrier": "/ccr/from-barrier",
}
_TOP_KEYS = ("key", "robots", "osc", "safety", "live")
_ROBOT_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_-]*$")


class StageFileError(ValueError):
    """A stage file or key file that cannot be used; the message is one line for the technician."""


@dataclass(frozen=True)
class RobotConfig:
    """One robot on stage: its name (as in the show script) and its player's address."""

    name: str
    host: str
    port: int

    @property
    def address(self) -> str:
        """``host:port`` as written in the stage file."""
        return f"{self.host}:{self.port}"


@dataclass(frozen=True)
class OscConfig:
    """Show control over OSC: where to listen, which addresses mean what, where events go."""

    listen: tuple[str, int]
    addresses: dict[str, str] = field(default_factory=lambda: dict(OSC_DEFAULT_ADDRESSES))
    send_targets: tuple[tuple[str, int], ...] = ()


@dataclass(frozen=True)
class LiveConfig:
    """The observers: ``ccr view``'s live stream and the MCAP recording (both optional)."""

    url: str | None = None
    record: Path | None = None


@dataclass(frozen=True)
class StageConfig:
    """A checked stage file: everything ``ccr run`` needs besides the plan."""

    path: Path
    key_path: Path
    key: bytes = field(repr=False)
    robots: dict[str, RobotConfig]
    osc: OscConfig | None = None
    lost_robot: str = "stop-all"
    live: LiveConfig = field(default_factory=LiveConfig)
    #: s without a valid message before the conductor declares a robot lost (the protocol's 0.3 s;
    #: the players keep their own 0.3 s whatever this says).
    silence: float = 0.3
    #: s past the plan before a robot that has not arrived (or is not done) is given up as lost.
    late_margin: float = DEFAULT_LATE_MARGIN


def parse_address(text: object) -> tuple[str, int]:
    """``host:port`` (``[v6]:port`` too) as (host, port); ``ValueError`` with the reason."""
    if not isinstance(text, str):
        raise ValueError('expected a string "host:port"')
    host, sep, port_text = text.rpartition(":")
    if not sep or not host or not port_text:
        raise ValueError(f'expected "host:port", e.g. "192.168.1.21:5005", not {text!r}')
    if host.startswith("[") and host.endswith("]"):
        host = host[1:-1]
    if not port_text.isdigit() or not 1 <= int(port_text) <= 65535:
        raise ValueError(f"the port must be a number from 1 to 65535, not {port_text!r}")
    if any(c.isspace() for c in host):
        raise ValueError(f"the host {host!r} contains a space")
    return host, int(port_text)


def new_key(path: str | os.PathLike[str]) -> Path:
    """Write a new show key to a new file ``path`` (mode 0600); never overwrites.

    The text is the player's own (``player.new_key_text``: 32 random bytes as 64 hex digits), so
    the file can be copied, pasted and checked by eye, and both ends read it with one rule.
    """
    target = Path(path)
    try:
        fd = os.open(target, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    except FileExistsError:
        raise StageFileError(
            f"{target} already exists; a show key is never overwritten (the robots hold the old one): "
            "remove it yourself or choose another name"
        ) from None
    except OSError as exc:
        raise StageFileError(f"{target}: cannot create the key file ({exc.strerror})") from None
    with os.fdopen(fd, "w", encoding="ascii") as handle:
        os.fchmod(handle.fileno(), 0o600)  # whatever the umask
        handle.write(player.new_key_text())
    return target


def read_key(path: Path, where: str = "") -> bytes:
    """The show key in ``path``, read by the player's own rule; ``StageFileError`` if missing or short."""
    prefix = f"{where}: " if where else ""
    if not path.exists():
        raise StageFileError(
            f"{prefix}the key file {path} does not exist; make one with `ccr run --new-key {path}` "
            "and copy it to every robot"
        )
    try:
        key: bytes = player.read_key(str(path))
    except player.PlayerError as exc:
        raise StageFileError(f"{prefix}{str(exc).rstrip('.')}") from None
    return key


class _Locator:
    """Line numbers of tables and keys in the TOML text (tomllib gives none for valid files)."""

    _HEADER = re.compile(r"^\s*\[\s*([^\[\]]+?)\s*\]\s*(#.*)?$")
    _KEY = re.compile(r"^\s*([A-Za-z0-9_.\"'-]+?)\s*=")

    def __init__(self, text: str) -> None:
        self.lines: dict[tuple[str, ...], int] = {}
        table: tuple[str, ...] = ()
        for number, line in enumerate(text.splitlines(), start=1):
            header = self._HEADER.match(line)
            if header:
                table = self._split(header.group(1))
                self.lines.setdefault(table, number)
                continue
            key = self._KEY.match(line)
            if key:
                self.lines.setdefault((*table, *self._split(key.group(1))), number)

    @staticmethod
    def _split(dotted: str) -> tuple[str, ...]:
        return tuple(part.strip().strip("\"'") for part in dotted.split("."))

    def line(self, *keys: str) -> int | None:
        """The first line of ``keys`` or, failing that, of the nearest enclosing table."""
        path = tuple(keys)
        while path:
            if path in self.lines:
                return self.lines[path]
            path = path[:-1]
        return None


class _Checker:
    def __init__(self, path: Path, text: str) -> None:
        self.path = path
        self.where = _Locator(text)

    def fail(self, keys: tuple[str, ...], problem: str) -> StageFileError:
        line = self.where.line(*keys)
        at = f"{self.path}:{line}" if line else str(self.path)
        name = ".".join(keys)
        return StageFileError(f"{at}: {name}: {problem}" if name else f"{at}: {problem}")

    def table(self, data: dict[str, Any], keys: tuple[str, ...], allowed: tuple[str, ...]) -> dict[str, Any]:
        value: Any = data
        for k in keys:
            value = value.get(k, {}) if isinstance(value, dict) else value
        if not isinstance(value, dict):
            raise self.fail(keys, f"must be a table ([{'.'.join(keys)}]), not a {type(value).__name__}")
        unknown = sorted(set(value) - set(allowed))
        if unknown:
            raise self.fail(
                (*keys, unknown[0]), f"unknown key; the keys here are {', '.join(allowed)} (check the spelling)"
            )
        return value

    def string(self, value: object, keys: tuple[str, ...], what: str) -> str:
        if not isinstance(value, str) or not value:
            raise self.fail(keys, f"must be {what} in quotes")
        return value

    def address(self, value: object, keys: tuple[str, ...]) -> tuple[str, int]:
        try:
            return parse_address(value)
        except ValueError as exc:
            raise self.fail(keys, str(exc)) from None


def load_stage(path: str | os.PathLike[str], read_key_file: bool = True) -> StageConfig:
    """Read and check the stage file at ``path`` (and the key it names); ``StageFileError`` if wrong."""
    stage_path = Path(path)
    try:
        raw = stage_path.read_bytes()
    except FileNotFoundError:
        raise StageFileError(f"the stage file {stage_path} does not exist; give the path of your stage TOML") from None
    except IsADirectoryError:
        raise StageFileError(f"the stage file {stage_path} is a folder; give the stage TOML file") from None
    except OSError as exc:
        raise StageFileError(f"cannot read the stage file {stage_path} ({exc.strerror})") from None
    try:
        text = raw.decode("utf-8")
        data = tomllib.loads(text)
    except UnicodeDecodeError:
        raise StageFileError(f"{stage_path}: not a text file (TOML is UTF-8 text)") from None
    except tomllib.TOMLDecodeError as exc:
        raise StageFileError(_toml_error(stage_path, str(exc))) from None
    check = _Checker(stage_path, text)
    top = check.table(data, (), _TOP_KEYS)
    if "key" not in top:
        raise check.fail((), 'no key file: add  key = "show.key"  (make it with `ccr run --new-key show.key`)')
    key_name = check.string(top["key"], ("key",), 'the key file\'s path, e.g. "show.key"')
    key_path = (stage_path.parent / key_name).resolve() if not Path(key_name).is_absolute() else Path(key_name)
    key = b""
    if read_key_file:
        line = check.where.line("key")
        key = read_key(key_path, f"{stage_path}:{line}: key" if line else f"{stage_path}: key")
    robots = _robots(check, top)
    lost_robot, silence, late_margin = _safety(check, top)
    return StageConfig(
        path=stage_path,
        key_path=key_path,
        key=key,
        robots=robots,
        osc=_osc(check, top),
        lost_robot=lost_robot,
        live=_live(check, top),
        silence=silence,
        late_margin=late_margin,
    )


def _toml_error(path: Path, message: str) -> str:
    # tomllib says "Invalid value (at line 3, column 9)"; put the place first, like a compiler.
    found = re.search(r"\(at line (\d+), column (\d+)\)", message)
    if found:
        what = message[: found.start()].strip()
        return f"{path}:{found.group(1)}:{found.group(2)}: not valid TOML ({what}); fix the syntax there"
    return f"{path}: not valid TOML ({message}); fix the syntax"


def _robots(check: _Checker, top: dict[str, Any]) -> dict[str, RobotConfig]:
    robots_table = top.get("robots")
    if not isinstance(robots_table, dict) or not robots_table:
        raise check.fail(("robots",), 'no robots: add a table per robot, e.g. [robots.Lamp] address = "host:port"')
    robots: dict[str, RobotConfig] = {}
    seen: dict[tuple[str, int], str] = {}
    for name in robots_table:
        keys = ("robots", name)
        entry = check.table(top, keys, ("address",))
        if not _ROBOT_NAME.match(name):
            raise check.fail(keys, "is not a robot name of the show script (letters, digits, _ and -)")
        if "address" not in entry:
            raise check.fail(keys, 'has no address: add  address = "host:port"  (where its player listens)')
        host, port = check.address(entry["address"], (*keys, "address"))
        if (host, port) in seen:
            raise check.fail((*keys, "address"), f"is also the address of {seen[host, port]}; each robot has its own")
        seen[host, port] = name
        robots[name] = RobotConfig(name, host, port)
    return robots


def _osc(check: _Checker, top: dict[str, Any]) -> OscConfig | None:
    if "osc" not in top:
        return None
    osc = check.table(top, ("osc",), ("listen", "addresses", "send"))
    if "listen" not in osc:
        raise check.fail(("osc",), 'has no listen address: add  listen = "0.0.0.0:53100"  or remove [osc]')
    listen = check.address(osc["listen"], ("osc", "listen"))
    addresses = dict(OSC_DEFAULT_ADDRESSES)
    given = check.table(top, ("osc", "addresses"), tuple(OSC_DEFAULT_ADDRESSES))
    for name, value in given.items():
        text = check.string(value, ("osc", "addresses", name), 'an OSC address such as "/ccr/go"')
        if not text.startswith("/") or any(c.isspace() for c in text):
            raise check.fail(
                ("osc", "addresses", name), f"an OSC address starts with / and has no spaces, not {text!r}"
            )
        addresses[name] = text
    clash = sorted({a for a in addresses.values() if list(addresses.values()).count(a) > 1})
    if clash:
        raise check.fail(("osc", "addresses"), f"{clash[0]} is given to two commands; give each its own address")
    send = check.table(top, ("osc", "send"), ("targets",))
    targets_value = send.get("targets", [])
    if not isinstance(targets_value, list):
        raise check.fail(("osc", "send", "targets"), 'must be a list, e.g. ["192.168.1.10:53000"]')
    targets = tuple(check.address(t, ("osc", "send", "targets")) for t in targets_value)
    return OscConfig(listen=listen, addresses=addresses, send_targets=targets)


def _safety(check: _Checker, top: dict[str, Any]) -> tuple[str, float, float]:
    safety = check.table(top, ("safety",), ("lost_robot", "silence", "late_margin"))
    policy = safety.get("lost_robot", "stop-all")
    if policy not in LOST_ROBOT_POLICIES:
        raise check.fail(
            ("safety", "lost_robot"), f'must be "stop-all" or "hold-at-barrier", not {policy!r}'
        )
    silence = safety.get("silence", DEFAULT_SILENCE)
    low, high = SILENCE_RANGE
    if isinstance(silence, bool) or not isinstance(silence, (int, float)) or not low <= silence <= high:
        raise check.fail(
            ("safety", "silence"), f"must be a number of seconds from {low:g} to {high:g} (default {DEFAULT_SILENCE:g})"
        )
    margin = safety.get("late_margin", DEFAULT_LATE_MARGIN)
    low, high = LATE_MARGIN_RANGE
    if isinstance(margin, bool) or not isinstance(margin, (int, float)) or not low <= margin <= high:
        raise check.fail(
            ("safety", "late_margin"),
            f"must be a number of seconds from {low:g} to {high:g} (default {DEFAULT_LATE_MARGIN:g})",
        )
    return str(policy), float(silence), float(margin)


def _live(check: _Checker, top: dict[str, Any]) -> LiveConfig:
    live = check.table(top, ("live",), ("url", "record"))
    url = live.get("url")
    if url is not None:
        url = check.string(url, ("live", "url"), 'a URL such as "http://127.0.0.1:8765"')
        if not url.startswith(("http://", "https://")):
            raise check.fail(("live", "url"), f'must start with http:// (ccr view\'s address), not {url!r}')
    record = live.get("record")
    record_path = None
    if record is not None:
        name = check.string(record, ("live", "record"), 'a file name such as "run.mcap"')
        record_path = Path(name) if Path(name).is_absolute() else (check.path.parent / name)
    return LiveConfig(url=url, record=record_path)


def write_stage(
    path: Path, key_path: Path, robots: dict[str, tuple[str, int]], lost_robot: str = "stop-all",
    osc_listen: tuple[str, int] | None = None, silence: float | None = None,
    late_margin: float | None = None,
) -> None:
    """Write a stage file (for ``--simulate`` and tests); ``load_stage`` reads it back."""
    from ccr.fileio import write_atomic

    lines = [f"key = {_quote(str(key_path))}", ""]
    for name, (host, port) in robots.items():
        lines += [f"[robots.{name}]", f"address = {_quote(f'{host}:{port}')}", ""]
    if osc_listen is not None:
        lines += ["[osc]", f"listen = {_quote(f'{osc_listen[0]}:{osc_listen[1]}')}", ""]
    lines += ["[safety]", f"lost_robot = {_quote(lost_robot)}"]
    if silence is not None:
        lines.append(f"silence = {silence!r}")
    if late_margin is not None:
        lines.append(f"late_margin = {late_margin!r}")
    lines.append("")
    write_atomic(path, "\n".join(lines))


def _quote(text: str) -> str:
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'
