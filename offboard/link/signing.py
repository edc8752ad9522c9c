"""MAVLink 2 signing keys: read from a file that only its owner may read; never printed. And the one-line
diagnosis of a link whose peer signs differently (``signature_problem``).

The key file holds the 32-byte secret, raw (32 bytes) or as 64 hexadecimal digits (one line). Like an ssh
private key, it is refused when its group or others have any access to it. No message of this module (or of
the link) ever includes the key or any part of it.
"""

from __future__ import annotations

import os
import stat
from pathlib import Path
from typing import TYPE_CHECKING

from offboard.errors import UserError

if TYPE_CHECKING:
    from offboard.link.codec import Codec

KEY_BYTES = 32


def load_signing_key(path: str | Path) -> bytes:
    """The 32-byte key in ``path``.

    Raises
    ------
    FileNotFoundError
        No such file.
    PermissionError
        The file is readable or writable by its group or others (``chmod 600 FILE``).
    ValueError
        Not 32 raw bytes nor 64 hex digits (the message gives the length, never the content).
    """
    p = Path(path)
    try:
        st = p.stat()
    except FileNotFoundError:
        raise FileNotFoundError(f"{p}: signing key file not found") from None
    if not stat.S_ISREG(st.st_mode):
        raise ValueError(f"{p}: signing key must be a regular file")
    if st.st_mode & 0o077:
        raise PermissionError(f"{p}: signing key file is accessible by group or others (mode "
                              f"{stat.S_IMODE(st.st_mode):03o}); run: chmod 600 {p}")
    if hasattr(os, "getuid") and st.st_uid != os.getuid():
        raise PermissionError(f"{p}: signing key file belongs to another user (uid {st.st_uid})")
    data = p.read_bytes()
    if len(data) == KEY_BYTES:
        return data
    text = data.strip()
    if len(text) == 2 * KEY_BYTES:
        try:
            return bytes.fromhex(text.decode("ascii"))
        except (UnicodeDecodeError, ValueError):
            pass
    raise ValueError(f"{p}: signing key must be {KEY_BYTES} raw bytes or {2 * KEY_BYTES} hex digits "
                     f"(the file has {len(data)} bytes)")


def signature_problem(codec: Codec, system_id: int) -> str | None:
    """Why nothing (or nothing useful) of ``system_id`` got through, when signing explains it; else None.

    Parameters
    ----------
    codec
        The link's codec (``Link.mav``): whether it signs, and what its signature check saw per system.
    system_id
        The system the caller waited for (the vehicle).

    Returns
    -------
    str | None
        One line: with a key, how many frames of ``system_id`` failed the check (unsigned, or signed with
        another key or replayed); without one, that ``system_id`` signs its frames, so it refuses our unsigned
        commands. The caller adds what it waited for ("no heartbeat ...: <this>").
    """
    sig = codec.signatures
    if codec.signing.secret_key is not None:
        unsigned, other = sig.unsigned[system_id], sig.other_key[system_id]
        if not unsigned and not other:
            return None
        parts = [f"{n} {what}" for n, what in ((unsigned, "unsigned"),
                                                (other, "signed with another key or replayed")) if n]
        return (f"{unsigned + other} frames from system {system_id} failed the signature check "
                f"({', '.join(parts)}); the vehicle must sign with the key of --signing-key")
    if sig.unchecked[system_id]:
        return (f"system {system_id} signs its frames and this link does not: it refuses our unsigned "
                f"commands; give its key with --signing-key")
    return None


def signing_key_option(path: Path | None, flag: str = "--signing-key") -> bytes | None:
    """The 32-byte MAVLink 2 signing key of a ``--signing-key FILE`` option (None without the option).

    The one check of a key file for every subcommand (:func:`load_signing_key`: a regular file of the user's own,
    mode 600 or stricter, 32 raw bytes or 64 hex digits).

    Raises
    ------
    UserError
        One line naming the flag and what is wrong with the file (never its content).
    """
    if path is None:
        return None
    try:
        return load_signing_key(path)
    except (OSError, ValueError) as exc:
        raise UserError(f"{flag}: {exc}") from None
