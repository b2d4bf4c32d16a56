"""MAVLink 2 signing against a real ``otter-autopilot --signing-key`` over UDP: unsigned and
wrongly signed commands refused, a replayed signed packet refused, signed ones accepted,
telemetry still flowing (signed), the refusals counted and announced; MAVProxy with the
passphrase drives the boat."""

from __future__ import annotations

import os
import socket
import time
from pathlib import Path

import pytest
import sitl_support as _sitl
from mavproxy_console import MAVPROXY, MavproxyConsole

os.environ["MAVLINK20"] = "1"
from pymavlink.dialects.v20 import common as mavlink

from autopilot.node.signing import SigningKeyError, load_signing_key, passphrase_to_key
from gcs.connection import VehicleConnection, VehicleUnreachable

SCENARIO = Path(__file__).resolve().parents[2] / "missions" / "default.toml"
START_TIMEOUT_S = 30.0
PASSPHRASE = "otter-harbour-7"
FORCE = 21196.0  # arm without the pre-arm checks (no plant here)


def _key_file(path: Path, text: str, mode: int = 0o600) -> Path:
    path.write_text(text)
    path.chmod(mode)
    return path


def _arm(armed: bool) -> mavlink.MAVLink_command_long_message:
    return mavlink.MAVLink_command_long_message(
        1, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, float(armed), FORCE, 0, 0, 0, 0, 0
    )


def _acks_and_heartbeats(sock: socket.socket, seconds: float) -> tuple[list, list]:
    """(COMMAND_ACKs, HEARTBEATs) the raw socket receives in ``seconds`` (signatures not
    checked here: the parser has no key)."""
    parser = mavlink.MAVLink(None)
    parser.robust_parsing = True
    acks, beats = [], []
    deadline = time.monotonic() + seconds
    while (left := deadline - time.monotonic()) > 0:
        sock.settimeout(left)
        try:
            data = sock.recv(65535)
        except TimeoutError:
            break
        for msg in parser.parse_buffer(data) or ():
            if msg.get_type() == "COMMAND_ACK":
                acks.append(msg)
            elif msg.get_type() == "HEARTBEAT" and msg.get_srcComponent() == 1:
                beats.append(msg)
    return acks, beats


def test_key_files_are_checked_and_never_echoed(tmp_path):
    hex_key = "ab" * 32
    assert load_signing_key(_key_file(tmp_path / "k", hex_key + "\n")) == bytes.fromhex(hex_key)
    with pytest.raises(SigningKeyError, match=r"by group or others \(mode 0644"):
        load_signing_key(_key_file(tmp_path / "open", hex_key, 0o644))
    with pytest.raises(SigningKeyError, match="expected 64 hex characters") as error:
        load_signing_key(_key_file(tmp_path / "short", "abcd"))
    assert "abcd" not in str(error.value)
    phrase = _key_file(tmp_path / "p", PASSPHRASE + "\n")
    assert load_signing_key(passphrase_file=phrase) == passphrase_to_key(PASSPHRASE)
    with pytest.raises(SigningKeyError, match="not both"):
        load_signing_key(tmp_path / "k", phrase)


def test_unsigned_refused_signed_accepted_replay_refused_telemetry_flows(start_autopilot, tmp_path):
    key = bytes(range(32))
    key_file = _key_file(tmp_path / "key.hex", key.hex())
    gcs_url, client_url = _sitl.gcs_listen_link()
    autopilot = start_autopilot(gcs_urls=[gcs_url], extra_args=["--signing-key", str(key_file)])
    port = int(gcs_url.rsplit(":", 1)[1])
    with VehicleConnection(client_url, signing_key=key) as link:
        link.wait_heartbeat(START_TIMEOUT_S)
        raw = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        raw.bind(("127.0.0.1", 0))
        try:
            # unsigned ARM: no answer, not armed; telemetry still reaches the raw socket
            unsigned = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
            raw.sendto(_arm(True).pack(unsigned), ("127.0.0.1", port))
            acks, beats = _acks_and_heartbeats(raw, 2.5)
            assert acks == [] and beats, "no ACK to the unsigned ARM, heartbeats flow"
            assert all(b.get_header().incompat_flags & 1 for b in beats), "telemetry is signed"
            assert not beats[-1].base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
            # signed with another key: refused too
            other = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
            other.signing.secret_key, other.signing.sign_outgoing = b"\x07" * 32, True
            other.signing.timestamp = link._link.mav.signing.timestamp
            raw.sendto(_arm(True).pack(other), ("127.0.0.1", port))
            assert _acks_and_heartbeats(raw, 1.0)[0] == []
            # signed with the key: accepted, armed
            signer = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
            signer.signing.secret_key, signer.signing.sign_outgoing = key, True
            signer.signing.link_id = 7
            signer.signing.timestamp = link._link.mav.signing.timestamp + 1000
            packet = bytes(_arm(True).pack(signer))
            raw.sendto(packet, ("127.0.0.1", port))
            acks, beats = _acks_and_heartbeats(raw, 2.0)
            assert [a.result for a in acks] == [mavlink.MAV_RESULT_ACCEPTED]
            assert beats[-1].base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
            # disarm (signed), then the ARM packet replayed byte for byte: refused
            raw.sendto(bytes(_arm(False).pack(signer)), ("127.0.0.1", port))
            assert [a.result for a in _acks_and_heartbeats(raw, 1.5)[0]] == [0]
            raw.sendto(packet, ("127.0.0.1", port))
            acks, beats = _acks_and_heartbeats(raw, 2.0)
            assert acks == [] and not beats[-1].base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        finally:
            raw.close()
        # the ground station with the key still commands; the refusals are counted
        link.command_accepted(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, (1.0, FORCE))
        link.command_accepted(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, (0.0, FORCE))
        counts = []
        deadline = time.monotonic() + 5.0
        while 3 not in counts and time.monotonic() < deadline:
            msg = link.recv(0.5)
            if msg is not None and msg.get_type() == "SYS_STATUS":
                counts.append(msg.errors_count1)
        assert counts and counts[-1] == 3, counts  # unsigned, another key, the replay
        assert link.signing_refused == 0  # everything the vehicle sent us was signed
    log = autopilot.log_text()
    assert key.hex() not in log
    assert autopilot.running, log


def test_a_ground_station_without_the_key_is_told_why(start_autopilot, tmp_path):
    key_file = _key_file(tmp_path / "key.hex", "cd" * 32)
    gcs_url, client_url = _sitl.gcs_link()  # the autopilot sends to us
    start_autopilot(gcs_urls=[gcs_url], extra_args=["--signing-key", str(key_file)])
    with (
        VehicleConnection(client_url, signing_key=b"\x01" * 32) as link,
        pytest.raises(VehicleUnreachable, match="signed with another key"),
    ):
        link.wait_heartbeat(8.0)


@pytest.mark.slow
@pytest.mark.skipif(not MAVPROXY.exists(), reason="MAVProxy not installed")
def test_mavproxy_with_the_passphrase_drives_the_boat(start_autopilot, start_plant, tmp_path):
    phrase = _key_file(tmp_path / "passphrase", PASSPHRASE + "\n")
    plant = start_plant(SCENARIO, tmp_path / "truth.csv", duration_s=600)
    mavproxy_gcs, mavproxy_url = _sitl.gcs_link()
    autopilot = start_autopilot(
        gcs_urls=[mavproxy_gcs],
        plant_url=plant.autopilot_url,
        extra_args=["--signing-passphrase-file", str(phrase)],
    )
    console = MavproxyConsole(mavproxy_url, tmp_path)
    try:
        console.send(f"signing key {PASSPHRASE}")
        console.expect(r"Detected vehicle 1:1", START_TIMEOUT_S)
        console.send("mode GUIDED")
        console.expect(r"GUIDED>", 15.0)
        console.send("arm throttle")
        console.expect(r"ARMED", 15.0)
        console.send("disarm")
        console.expect(r"DISARMED", 15.0)
    finally:
        console.stop()
    assert "refused" not in autopilot.log_text()
