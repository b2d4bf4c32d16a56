"""MAVLink 2 message signing: the secret key, what may pass unsigned, and the shared state.

Follows https://mavlink.io/en/guide/message_signing.html: a signed packet sets
``incompat_flags`` bit 0 and carries 13 more bytes, the link id, a 48-bit timestamp in units
of 10 us since 2015-01-01 00:00:00 UTC, and the first 6 bytes of
SHA-256(secret_key + header + payload + CRC + link id + timestamp). A receiver refuses a
packet whose signature does not match, and a replay: per stream (link id, system,
component) the timestamp must grow; a new stream may start at most one minute behind the
receiver's own timestamp.

The key comes from a file, never from the command line (where ``ps`` shows it):

- ``--signing-key FILE``: the 32-byte key as 64 hex characters (whitespace around it is
  allowed);
- ``--signing-passphrase-file FILE``: a passphrase; the key is SHA-256 of its ASCII bytes,
  what MAVProxy's ``signing setup PASSPHRASE`` and ``signing key PASSPHRASE`` use.

Either file must be readable by its owner only (mode 0600 or stricter, as ssh asks of a
private key); the key is never printed or logged.

With a key, the autopilot accepts unsigned only the messages in :data:`UNSIGNED_ALLOWED`
(radio status and read-only requests: parameter and plan downloads); everything that could
change its state must be signed: commands, plan uploads and clears, parameter sets,
MANUAL_CONTROL, SET_POSITION_TARGET_*, and HEARTBEAT (the GCS failsafe trusts it).
"""

from __future__ import annotations

import argparse
import hashlib
import os
import stat
import time
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")

from pymavlink.dialects.v20 import common as mavlink

__all__ = [
    "KEY_BYTES",
    "UNSIGNED_ALLOWED",
    "SigningKeyError",
    "add_signing_options",
    "allow_unsigned",
    "load_signing_key",
    "new_signing_state",
    "passphrase_to_key",
    "signing_timestamp",
]

KEY_BYTES = 32
"""Length of a MAVLink 2 secret key [bytes]."""

_EPOCH_2015_S = 1420070400
"""2015-01-01 00:00:00 UTC in Unix time [s]: the origin of signing timestamps."""

UNSIGNED_ALLOWED = frozenset(
    {
        mavlink.MAVLINK_MSG_ID_RADIO_STATUS,
        mavlink.MAVLINK_MSG_ID_PARAM_REQUEST_READ,
        mavlink.MAVLINK_MSG_ID_PARAM_REQUEST_LIST,
        mavlink.MAVLINK_MSG_ID_MISSION_REQUEST_LIST,
        mavlink.MAVLINK_MSG_ID_MISSION_REQUEST_INT,
        mavlink.MAVLINK_MSG_ID_MISSION_REQUEST,
    }
)
"""Message ids a vehicle with a key accepts unsigned: none of them changes its state."""


class SigningKeyError(ValueError):
    """A key or passphrase file that cannot be used; the message names the file, never the
    key."""


def passphrase_to_key(passphrase: str) -> bytes:
    """The 32-byte key of a passphrase: SHA-256 of its ASCII bytes (MAVProxy's
    ``signing setup``)."""
    return hashlib.sha256(passphrase.encode("ascii")).digest()


def _read_private(path: Path, what: str) -> str:
    try:
        info = path.stat()
    except OSError as err:
        raise SigningKeyError(f"{what} {path}: cannot read: {err.strerror}") from None
    if not stat.S_ISREG(info.st_mode):
        raise SigningKeyError(f"{what} {path}: expected a regular file")
    if info.st_mode & 0o077:
        raise SigningKeyError(
            f"{what} {path}: readable or writable by group or others (mode "
            f"{stat.S_IMODE(info.st_mode):04o}); expected 0600 or stricter: chmod 600 {path}"
        )
    try:
        return path.read_text(encoding="ascii")
    except (OSError, UnicodeDecodeError) as err:
        reason = err.strerror if isinstance(err, OSError) else "not ASCII text"
        raise SigningKeyError(f"{what} {path}: cannot read: {reason}") from None


def load_signing_key(
    key_file: Path | None = None, passphrase_file: Path | None = None
) -> bytes | None:
    """The secret key from ``--signing-key`` or ``--signing-passphrase-file``, or None.

    Raises
    ------
    SigningKeyError
        Both files given, a file others may read, a key that is not 64 hex characters, an
        empty or non-ASCII passphrase.
    """
    if key_file is not None and passphrase_file is not None:
        raise SigningKeyError("give --signing-key or --signing-passphrase-file, not both")
    if key_file is not None:
        text = _read_private(Path(key_file), "signing key file").strip()
        if len(text) != 2 * KEY_BYTES or any(c not in "0123456789abcdefABCDEF" for c in text):
            raise SigningKeyError(
                f"signing key file {key_file}: expected {2 * KEY_BYTES} hex characters "
                f"(a {KEY_BYTES}-byte key), got {len(text)} characters"
                + ("" if len(text) != 2 * KEY_BYTES else " that are not all hex digits")
            )
        return bytes.fromhex(text)
    if passphrase_file is not None:
        passphrase = _read_private(Path(passphrase_file), "signing passphrase file").strip()
        if not passphrase:
            raise SigningKeyError(f"signing passphrase file {passphrase_file}: it is empty")
        return passphrase_to_key(passphrase)
    return None


def signing_timestamp(unix_s: float | None = None) -> int:
    """Signing timestamp of ``unix_s`` (default now) [10 us since 2015-01-01 UTC]."""
    now = time.time() if unix_s is None else unix_s
    return int((max(now, _EPOCH_2015_S) - _EPOCH_2015_S) * 100_000)


def allow_unsigned(_mav: object, msg_id: int) -> bool:
    """pymavlink's ``allow_unsigned_callback`` of a vehicle with a key."""
    return msg_id in UNSIGNED_ALLOWED


def new_signing_state(
    key: bytes, *, link_id: int = 0, unsigned_ok: bool = False
) -> mavlink.MAVLinkSigning:
    """A pymavlink signing state: signs outgoing packets, checks incoming ones.

    Share one state among every decoder of the links that must refuse replays: the replay
    check keeps the last timestamp of each stream in it.

    Parameters
    ----------
    key : bytes
        The 32-byte secret key.
    link_id : int
        Our link id in the signatures we make, 0..255.
    unsigned_ok : bool
        Accept every unsigned message (a ground station reading a vehicle without a key);
        otherwise only :data:`UNSIGNED_ALLOWED`.
    """
    if len(key) != KEY_BYTES:
        raise SigningKeyError(f"signing key: expected {KEY_BYTES} bytes, got {len(key)}")
    if not 0 <= link_id <= 255:
        raise SigningKeyError(f"signing link id: expected 0..255, got {link_id}")
    state = mavlink.MAVLinkSigning()
    state.secret_key = bytes(key)
    state.sign_outgoing = True
    state.link_id = link_id
    state.timestamp = signing_timestamp()
    state.allow_unsigned_callback = (lambda _mav, _msg_id: True) if unsigned_ok else allow_unsigned
    return state


def add_signing_options(parser: argparse.ArgumentParser) -> None:
    """``--signing-key FILE`` and ``--signing-passphrase-file FILE``, as every program spells
    them (read them with :func:`load_signing_key`)."""
    group = parser.add_argument_group("MAVLink 2 signing")
    group.add_argument(
        "--signing-key",
        type=Path,
        default=None,
        metavar="FILE",
        help="sign with this key: a file (mode 0600) holding 64 hex characters",
    )
    group.add_argument(
        "--signing-passphrase-file",
        type=Path,
        default=None,
        metavar="FILE",
        help="sign with SHA-256 of the passphrase in this file (MAVProxy's 'signing setup')",
    )
