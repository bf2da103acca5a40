"""The wire format of the robot protocol (version 1), written once for the client and the server.

The protocol itself (framing, requests, replies, error codes, the watchdog) is documented in
:mod:`peg_envs.robots.remote`. This module holds what both ends must agree on, and the rules that keep a
hostile peer from hurting the other end:

* **Bounded decode.** A payload is at most :data:`MAX_MESSAGE_BYTES` (the server's ``max_message_bytes``), at
  most :data:`PRE_AUTH_MAX_BYTES` before a connection has shown a valid token, and nested at most
  :data:`MAX_DEPTH` deep: the nesting is counted before ``json`` sees the payload, so no frame can drive the
  parser into a ``RecursionError``, and counted in time linear in the payload's size whatever it holds.
* **Finite numbers only.** ``NaN``, ``Infinity`` and numbers that overflow a float (``1e999``) are refused on
  decode; integers are limited to 64 bits; :func:`encode_message` refuses to write a non-finite number.
"""

from __future__ import annotations

import json
import math
import re
import struct
from typing import Any

import numpy as np

from peg_envs.robots.base import STATE_FIELDS, ToolState

PROTOCOL_VERSION = 1
#: default largest payload (bytes) either side accepts
MAX_MESSAGE_BYTES = 64 * 1024
#: largest payload (bytes) the server accepts from a connection that has not yet shown a valid token; a
#: ``hello`` with a token is about 100 bytes
PRE_AUTH_MAX_BYTES = 1024
#: deepest nesting of arrays and objects a payload may have (protocol messages need 5)
MAX_DEPTH = 32
#: fewest characters a server token may have: with the per-host lockout it keeps guessing hopeless
MIN_TOKEN_LENGTH = 16
#: default watchdog period of the server (s)
DEFAULT_WATCHDOG = 0.25
#: default TCP port of ``peg-robot-server``
DEFAULT_PORT = 47011
#: longest error message a reply carries (characters); longer ones are cut
MAX_ERROR_MESSAGE = 300
HEADER = struct.Struct("!I")
#: the state's arrays as a message carries them
STATE_VECTORS = STATE_FIELDS
# A JSON string with its escapes; the closing quote is optional so that an unclosed string ends the match at the
# end of the payload: a required one would restart the scan at every later quote, quadratic in the size. The two
# branches start on different bytes, so a match never backtracks: one left-to-right pass over the payload.
_STRING = re.compile(rb'"[^"\\]*(?:\\.[^"\\]*)*"?', re.DOTALL)
# +1 for an opening bracket, -1 for a closing one, 0 for any other byte
_BRACKET_STEP = np.zeros(256, dtype=np.int8)
_BRACKET_STEP[[ord("["), ord("{")]] = 1
_BRACKET_STEP[[ord("]"), ord("}")]] = -1
_MAX_INT_DIGITS = 20  # 2**64 has 20 digits


class ProtocolError(ValueError):
    """A message that breaks the protocol; ``code`` is one of the error codes in :mod:`peg_envs.robots.remote`."""

    def __init__(self, code: str, message: str) -> None:
        super().__init__(f"{code}: {message}")
        self.code = code
        self.message = message


def _reject_constant(name: str) -> float:
    raise ValueError(f"{name} is not a finite number")


def _finite_float(text: str) -> float:
    value = float(text)
    if not math.isfinite(value):
        raise ValueError(f"{text[:20]} overflows a float")
    return value


def _bounded_int(text: str) -> int:
    if len(text.lstrip("-")) > _MAX_INT_DIGITS:
        raise ValueError("integer beyond 64 bits")
    value = int(text)
    if not -(2**63) <= value < 2**63:
        raise ValueError("integer beyond 64 bits")
    return value


def nesting_depth_exceeds(payload: bytes, max_depth: int) -> bool:
    """Whether arrays and objects in ``payload`` nest deeper than ``max_depth`` (brackets in strings do not count).

    Linear in the payload's size whatever it holds: strings are cut out in one regex pass, the running depth of
    the remaining brackets is a cumulative sum in numpy."""
    if payload.count(b"[") + payload.count(b"{") <= max_depth:
        return False  # the common case, at C speed: too few brackets to nest that deep
    structure = _STRING.sub(b"", payload)
    if structure.count(b"[") + structure.count(b"{") <= max_depth:
        return False
    depth = np.cumsum(_BRACKET_STEP[np.frombuffer(structure, dtype=np.uint8)], dtype=np.int64)
    return bool(depth.max() > max_depth)


def decode_payload(payload: bytes, max_depth: int = MAX_DEPTH) -> dict[str, Any]:
    """Parse one frame's payload; raise :class:`ProtocolError` (``bad_message``) unless it is a JSON object
    of finite numbers nested at most ``max_depth`` deep."""
    if nesting_depth_exceeds(payload, max_depth):
        raise ProtocolError("bad_message", f"payload nests deeper than {max_depth} levels")
    try:
        message = json.loads(
            payload.decode("utf-8"), parse_constant=_reject_constant, parse_float=_finite_float, parse_int=_bounded_int
        )
    except (UnicodeDecodeError, ValueError, RecursionError) as error:
        raise ProtocolError("bad_message", f"payload is not JSON of finite numbers: {str(error)[:120]}") from None
    if not isinstance(message, dict):
        raise ProtocolError("bad_message", "payload must be a JSON object")
    return message


def encode_message(message: dict[str, Any]) -> bytes:
    """Serialize one message to a length-prefixed frame; raise :class:`ProtocolError` (``out_of_range``) if it
    holds a non-finite number, (``bad_message``) if it holds something JSON cannot carry."""
    try:
        payload = json.dumps(message, allow_nan=False, separators=(",", ":")).encode("utf-8")
    except ValueError:
        raise ProtocolError("out_of_range", "message holds a non-finite number (NaN or infinity)") from None
    except (TypeError, RecursionError) as error:
        raise ProtocolError("bad_message", f"message cannot be encoded as JSON: {str(error)[:120]}") from None
    return HEADER.pack(len(payload)) + payload


def frame_length(header: bytes, max_bytes: int) -> int:
    """Length announced by a 4-byte header; raise :class:`ProtocolError` (``too_large``) over ``max_bytes``."""
    (length,) = HEADER.unpack(header)
    if length > max_bytes:
        raise ProtocolError("too_large", f"message of {length} bytes exceeds the limit of {max_bytes} bytes")
    return length


def token_problem(token: str) -> str | None:
    """Why ``token`` cannot be a server's shared token (too short, not text UTF-8 can carry), or None if it can."""
    if not isinstance(token, str):
        return "the token must be a string"
    try:
        token.encode("utf-8")
    except UnicodeEncodeError:
        return "the token is not valid UTF-8 (e.g. bytes an environment variable could not decode)"
    if len(token) < MIN_TOKEN_LENGTH:
        return (f"the token has {len(token)} characters, fewer than the {MIN_TOKEN_LENGTH} required "
                "(generate one: python -c 'import secrets; print(secrets.token_urlsafe(24))')")
    return None


def error_reply(request_id: int | None, code: str, message: str) -> dict[str, Any]:
    """A refusal, its message cut to :data:`MAX_ERROR_MESSAGE` characters."""
    if len(message) > MAX_ERROR_MESSAGE:
        message = message[: MAX_ERROR_MESSAGE - 3] + "..."
    return {"v": PROTOCOL_VERSION, "id": request_id, "ok": False, "error": {"code": code, "message": message}}


def to_json(value: Any) -> Any:
    """Numpy arrays and scalars (also inside dicts, lists and tuples) to plain JSON values."""
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, dict):
        return {str(key): to_json(item) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return [to_json(item) for item in value]
    return value


def state_to_dict(state: ToolState) -> dict[str, Any]:
    """JSON-ready form of a :class:`ToolState` (extras must hold JSON-compatible values or numpy arrays)."""
    result: dict[str, Any] = {name: np.asarray(getattr(state, name), dtype=float).tolist() for name in STATE_VECTORS}
    result["time"] = float(state.time)
    result["extras"] = to_json(dict(state.extras))
    return result


def state_from_dict(data: dict[str, Any]) -> ToolState:
    """Inverse of :func:`state_to_dict`; lists in ``extras`` come back as float arrays."""
    vectors = {name: np.asarray(data[name], dtype=float) for name in STATE_VECTORS}
    extras = {
        key: np.asarray(value, dtype=float) if isinstance(value, list) else value
        for key, value in data.get("extras", {}).items()
    }
    return ToolState(**vectors, time=float(data["time"]), extras=extras)
