"""The stage protocol's framing and authentication (``player.Channel``) over real socket pairs.

Both ends are the one implementation the player and the conductor share; the attacks are raw
bytes written into the link, and every wait is bounded.
"""

from __future__ import annotations

import hashlib
import hmac
import select as select_module
import socket
import struct
import threading
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ccr.targets.ev3 import player

KEY = b"0123456789abcdef0123456789abcdef"


def _pair(player_key: bytes = KEY, conductor_key: bytes = KEY) -> tuple[player.Channel, player.Channel]:
    """A conductor and a player channel over a socket pair, handshake done (or its errors raised)."""
    a, b = socket.socketpair()
    result: dict[str, object] = {}

    def accept() -> None:
        try:
            result["player"] = player.Channel.accept(b, player_key, timeout=2.0, robot="Bot")
        except player.ProtocolError as exc:
            result["player"] = exc

    thread = threading.Thread(target=accept)
    thread.start()
    try:
        conductor = player.Channel.connect(a, conductor_key, timeout=2.0)
    finally:
        thread.join(timeout=5.0)
    side = result["player"]
    if isinstance(side, Exception):
        raise side
    assert isinstance(side, player.Channel)
    return conductor, side


@pytest.fixture
def link() -> Iterator[tuple[player.Channel, player.Channel]]:
    conductor, side = _pair()
    try:
        yield conductor, side
    finally:
        conductor.close()
        side.close()


def test_handshake_derives_one_session_and_messages_pass_both_ways(link: tuple[player.Channel, player.Channel]) -> None:
    conductor, side = link
    assert conductor.established and side.established
    assert conductor.session == side.session and conductor.session_key == side.session_key
    assert conductor.session_key not in (None, KEY)
    assert conductor.welcome is not None and conductor.welcome["robot"] == "Bot"
    assert conductor.send("sync", t=1.5) == 2  # ready was the conductor's seq 1
    msg = side.receive(timeout=1.0)
    assert msg is not None and msg["type"] == "sync" and msg["t"] == 1.5 and msg["seq"] == 2
    side.send("clock", echo=msg["seq"], t=9.0)
    back = conductor.receive(timeout=1.0)
    assert back is not None and back["type"] == "clock" and back["echo"] == 2
    assert side.receive(timeout=0.0) is None  # nothing else waits


def test_two_sessions_never_share_a_key() -> None:
    first, first_player = _pair()
    second, second_player = _pair()
    try:
        assert first.session_key != second.session_key and first.session != second.session
    finally:
        for ch in (first, first_player, second, second_player):
            ch.close()


def test_wrong_key_is_refused_with_a_clear_message_on_both_sides() -> None:
    a, b = socket.socketpair()
    errors: dict[str, player.ProtocolError] = {}

    def accept() -> None:
        try:
            player.Channel.accept(b, KEY, timeout=2.0)
        except player.HandshakeError as exc:
            errors["player"] = exc

    thread = threading.Thread(target=accept)
    thread.start()
    with pytest.raises(player.HandshakeError) as conductor_error:
        player.Channel.connect(a, b"another key, not the show's one", timeout=2.0)
    thread.join(timeout=5.0)
    assert "wrong key" in errors["player"].reason and "show key" in errors["player"].reason
    assert "refused the handshake" in conductor_error.value.reason
    assert "wrong key" in conductor_error.value.reason and "not authenticated" in conductor_error.value.reason


def test_a_welcome_under_another_key_is_refused_by_the_conductor() -> None:
    # A player impostor (or a player with another key that still answers): its welcome fails.
    a, b = socket.socketpair()
    try:
        b.sendall(player.encode_frame({"type": "welcome", "seq": 1, "session": "x", "protocol": 1,
                                       "nonce": "00" * player.NONCE_SIZE}, b"some other key material"))
        with pytest.raises(player.HandshakeError, match="wrong key"):
            player.Channel.connect(a, KEY, timeout=2.0)
    finally:
        b.close()


def _session_frame(channel: player.Channel, seq: int, **fields: object) -> bytes:
    payload = {"type": "ping", "seq": seq, "session": channel.session, **fields}
    return player.encode_frame(payload, channel.session_key)


def _refused(side: player.Channel) -> str:
    with pytest.raises(player.Refused) as info:
        side.receive(timeout=1.0)
    return info.value.reason


def test_forged_tag_is_refused_and_the_link_goes_on(link: tuple[player.Channel, player.Channel]) -> None:
    conductor, side = link
    frame = bytearray(_session_frame(conductor, 5, note="forged"))
    frame[-1] ^= 0x01
    conductor.send_raw(bytes(frame))
    assert "does not verify" in _refused(side)
    conductor.send("ping")
    msg = side.receive(timeout=1.0)
    assert msg is not None and msg["type"] == "ping"


def test_one_altered_payload_byte_is_refused(link: tuple[player.Channel, player.Channel]) -> None:
    conductor, side = link
    frame = bytearray(_session_frame(conductor, 5, speed=100))
    at = frame.index(b"100")
    frame[at] = ord("9")
    conductor.send_raw(bytes(frame))
    assert "forged or altered" in _refused(side)
    assert side.established and not side.closed


def test_unparsable_json_under_a_forged_tag_is_only_a_refusal(link: tuple[player.Channel, player.Channel]) -> None:
    conductor, side = link
    for body in (b"[" * 100_000, b"\xff\xfe not utf-8", b"[1, 2]", b'{"type": 1, "seq": 2}'):
        frame = player.HEADER.pack(player.MAGIC, player.PROTOCOL_VERSION, len(body)) + body + bytes(range(32))
        conductor.send_raw(frame)
        assert "does not verify" in _refused(side)
    # The same bodies under the right key are refused as no message of this session.
    body = b"[" * 100_000
    head = player.HEADER.pack(player.MAGIC, player.PROTOCOL_VERSION, len(body)) + body
    assert conductor.session_key is not None
    conductor.send_raw(head + hmac.new(conductor.session_key, head, hashlib.sha256).digest())
    assert "not a message of this session" in _refused(side)


def test_unsigned_frame_is_refused(link: tuple[player.Channel, player.Channel]) -> None:
    conductor, side = link
    conductor.send_raw(player.encode_frame({"type": "estop", "seq": 9, "session": conductor.session}, None))
    assert "unsigned" in _refused(side)


def test_frame_replayed_from_an_earlier_session_is_refused() -> None:
    old, old_player = _pair()
    recorded = _session_frame(old, 2, note="recorded")
    old.close()
    old_player.close()
    conductor, side = _pair()
    try:
        conductor.send_raw(recorded)
        reason = _refused(side)
        assert "another session" in reason and "replayed" in reason
    finally:
        conductor.close()
        side.close()


def test_repeated_and_out_of_order_seq_are_refused(link: tuple[player.Channel, player.Channel]) -> None:
    conductor, side = link
    conductor.sent_seq = 9  # the next send is seq 10
    conductor.send("ping")
    msg = side.receive(timeout=1.0)
    assert msg is not None and msg["seq"] == 10
    conductor.send_raw(_session_frame(conductor, 10))
    assert "seq 10 after 10" in _refused(side)
    conductor.send_raw(_session_frame(conductor, 7))
    assert "out of order" in _refused(side)


def test_truncated_frame_ends_the_link_with_its_reason(link: tuple[player.Channel, player.Channel]) -> None:
    conductor, side = link
    frame = _session_frame(conductor, 2)
    conductor.sock.sendall(frame[: len(frame) // 2])
    assert side.receive(timeout=0.2) is None  # half a frame is not a message yet
    conductor.sock.shutdown(socket.SHUT_WR)
    with pytest.raises(player.LinkError, match="truncated frame"):
        side.receive(timeout=1.0)
    assert side.closed


def test_a_send_racing_the_close_reports_why_the_link_closed(link: tuple[player.Channel, player.Channel]) -> None:
    # The conductor's heartbeat sends from its main thread while the worker thread reads. If the
    # send lands between the socket closing and the reason being recorded, the show used to be
    # reported lost for "connection closed" with no reason (a flaky stage test caught it). The
    # close is wrapped so that a send runs at exactly that moment.
    conductor, side = link
    raced: list[str] = []
    close = side.close

    def close_then_send() -> None:
        close()
        try:
            side.send("ping")
        except player.LinkError as exc:
            raced.append(exc.reason)

    side.close = close_then_send  # type: ignore[method-assign]
    frame = _session_frame(conductor, 2)
    conductor.sock.sendall(frame[: len(frame) // 2])
    conductor.sock.shutdown(socket.SHUT_WR)
    with pytest.raises(player.LinkError, match="truncated frame"):
        side.receive(timeout=1.0)
    assert len(raced) == 1 and "truncated frame" in raced[0], raced


def test_a_failed_send_leaves_the_peers_last_words_to_read(link: tuple[player.Channel, player.Channel]) -> None:
    # A player that gives the link up says why ("stopped", its reason) and closes. The conductor's
    # heartbeat, sent from its main thread, may hit that close before the worker thread has read
    # the "stopped": the send fails. The socket must stay readable, or the reason in its buffer
    # is thrown away and the show is reported lost for "broke while sending".
    conductor, side = link
    side.send("stopped", reason="silence")
    side.close()
    with pytest.raises(player.LinkError, match="broke while sending"):
        conductor.send("ping")
    assert not conductor.closed
    said = conductor.receive(timeout=1.0)
    assert said is not None and said["type"] == "stopped" and said["reason"] == "silence", said
    with pytest.raises(player.LinkError, match="closed the link"):
        conductor.receive(timeout=1.0)
    assert conductor.closed
    with pytest.raises(player.LinkError, match=r"is closed: .*broke while sending"):
        conductor.send("ping")  # nothing more is sent, and the first cause is named


def test_a_reader_whose_socket_another_thread_closed_says_why(
    link: tuple[player.Channel, player.Channel], monkeypatch: pytest.MonkeyPatch
) -> None:
    # The conductor's worker waits in select while another thread closes the link for a cause.
    # The reader must report that cause, not the select's "bad file descriptor" on the closed
    # socket. The wrapped select closes the link at exactly that moment.
    conductor, _side = link
    select = select_module.select

    def close_while_waiting(*args: Any) -> Any:
        conductor._broken("the link to Bot is out of step")
        return select(*args)

    monkeypatch.setattr(select_module, "select", close_while_waiting)
    with pytest.raises(player.LinkError, match="is closed: the link to Bot is out of step"):
        conductor.receive(timeout=0.5)


def test_oversized_length_is_refused_before_any_allocation(link: tuple[player.Channel, player.Channel]) -> None:
    conductor, side = link
    conductor.sock.sendall(player.HEADER.pack(player.MAGIC, player.PROTOCOL_VERSION, player.MAX_PAYLOAD + 1))
    with pytest.raises(player.LinkError, match="over the limit"):
        side.receive(timeout=1.0)


def test_before_the_handshake_the_limit_is_small() -> None:
    a, b = socket.socketpair()
    try:
        a.sendall(struct.pack(">4sBI", b"CCRS", 1, 100_000))
        with pytest.raises(player.HandshakeError, match="before the handshake"):
            player.Channel.accept(b, KEY, timeout=1.0)
    finally:
        a.close()


@pytest.mark.parametrize(
    ("data", "words"),
    [
        (b"\x00\xffgarbage that is no frame at all", "not a CCR stage frame"),
        (b"GET / HTTP/1.1\r\nHost: robot\r\n\r\n", "an HTTP request"),
        (b"CCRS\x07\x00\x00\x00\x02{}" + bytes(32), "protocol version 7"),
    ],
    ids=["garbage", "http", "version"],
)
def test_bytes_that_are_no_frame_are_refused_at_the_handshake(data: bytes, words: str) -> None:
    a, b = socket.socketpair()
    try:
        a.sendall(data)
        with pytest.raises(player.HandshakeError, match=words):
            player.Channel.accept(b, KEY, timeout=1.0)
    finally:
        a.close()


def test_garbage_inside_a_session_closes_the_link(link: tuple[player.Channel, player.Channel]) -> None:
    conductor, side = link
    conductor.sock.sendall(b"POST /api HTTP/1.1\r\n\r\n")
    with pytest.raises(player.LinkError, match="HTTP request"):
        side.receive(timeout=1.0)


def test_silence_at_the_handshake_times_out() -> None:
    a, b = socket.socketpair()
    try:
        with pytest.raises(player.HandshakeError, match="no handshake"):
            player.Channel.accept(b, KEY, timeout=0.2)
    finally:
        a.close()


def test_a_hello_replayed_into_a_new_connection_never_completes() -> None:
    # A recorded hello is signed with the show key, so the player answers it; but only the holder
    # of the key can send the ready that the fresh session key signs.
    a, b = socket.socketpair()
    c, d = socket.socketpair()
    try:
        hello = player.encode_frame({"type": "hello", "seq": 0, "protocol": 1, "nonce": "ab" * player.NONCE_SIZE}, KEY)
        a.sendall(hello)
        c.sendall(hello)
        a.sendall(player.encode_frame({"type": "ready", "seq": 1, "session": "guess"}, b"not the key, 16+ bytes"))
        with pytest.raises(player.HandshakeError):
            player.Channel.accept(b, KEY, timeout=1.0)
        with pytest.raises(player.HandshakeError, match="no handshake"):
            player.Channel.accept(d, KEY, timeout=0.3)
    finally:
        a.close()
        c.close()


def test_key_files(tmp_path: Path) -> None:
    path = tmp_path / "show.key"
    path.write_text(player.new_key_text())
    key = player.read_key(str(path))
    assert len(key) == 64 and key == path.read_bytes().strip()
    path.write_text("short\n")
    with pytest.raises(player.PlayerError, match="at least 16"):
        player.read_key(str(path))


# --- invariants over any damage ---------------------------------------------------------------

def _fresh_link() -> tuple[player.Channel, player.Channel]:
    """A new established pair per example (a link that refused garbage is closed)."""
    return _pair()


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    fields=st.dictionaries(st.sampled_from(["speed", "at", "barrier", "note"]),
                           st.one_of(st.integers(-10**6, 10**6), st.floats(allow_nan=False), st.text(max_size=20)),
                           max_size=4),
    position=st.integers(min_value=0),
    flip=st.integers(min_value=1, max_value=255),
)
def test_no_damaged_frame_is_ever_obeyed(fields: dict[str, object], position: int, flip: int) -> None:
    # Invariant: a frame with any one byte changed is never returned as a message; the receiver
    # refuses it (Refused: the link goes on) or gives the link up (LinkError), and nothing else.
    conductor, side = _fresh_link()
    try:
        frame = bytearray(player.encode_frame(
            {"type": "release", "seq": 2, "session": conductor.session, **fields}, conductor.session_key))
        frame[position % len(frame)] ^= flip
        conductor.send_raw(bytes(frame))
        try:
            msg = side.receive(timeout=0.05)
        except player.ProtocolError:
            msg = None
        assert msg is None
        # Whatever happened, an intact frame after a refusal is still accepted.
        if not side.closed:
            conductor.send("ping")
            try:
                after = side.receive(timeout=0.5)
            except player.ProtocolError:
                after = None  # the damaged length swallowed the next frame's bytes
            assert after is None or (after["type"] == "ping" and after["seq"] == conductor.sent_seq)
    finally:
        conductor.close()
        side.close()


@settings(max_examples=80, deadline=None)
@given(data=st.binary(min_size=1, max_size=600))
def test_any_bytes_before_the_handshake_end_it_with_a_reason(data: bytes) -> None:
    # Invariant: whatever a stranger sends, the player's handshake ends with HandshakeError (or
    # times out) and never establishes a session.
    a, b = socket.socketpair()
    try:
        a.sendall(data)
        a.shutdown(socket.SHUT_WR)
        with pytest.raises(player.HandshakeError) as info:
            player.Channel.accept(b, KEY, timeout=0.3)
        assert info.value.reason
    finally:
        a.close()
        b.close()
