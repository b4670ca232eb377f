"""One pass over an MCAP file with uncompressed chunks (what `writer.write_bag` writes): the channels
and the raw message payloads per topic, as zero-copy views into the file's bytes.

rosbags parses every record through small file reads and each channel's QoS with a pure-Python
YAML parser, which takes ~3 ms of a 60-frame bag's ~12 ms budget; this walk takes ~0.7 ms.
Anything it does not handle (compressed chunks, other profiles) raises `Unsupported`, and the
caller falls back to rosbags.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass, field

MAGIC = b"\x89MCAP0\r\n"
_OP_HEADER, _OP_DATA_END, _OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE, _OP_CHUNK = 0x01, 0x0F, 0x03, 0x04, 0x05, 0x06
_RECORD = struct.Struct("<BQ")  # opcode, content length
_U16, _U32 = struct.Struct("<H"), struct.Struct("<I")
_MESSAGE_HEADER = 2 + 4 + 8 + 8  # channel id, sequence, log time, publish time
_CHUNK_HEADER = struct.Struct("<QQQI")  # start time, end time, uncompressed size, crc


class Unsupported(Exception):
    """The file uses an MCAP feature this walk leaves to rosbags."""


@dataclass(frozen=True)
class Schema:
    name: str  # the message type, e.g. sensor_msgs/msg/Image
    encoding: str  # ros2msg, ros2idl
    definition: str


@dataclass
class McapScan:
    """Per topic: the schema and the message payloads (memoryviews), in file order."""

    schemas: dict[str, Schema] = field(default_factory=dict)
    messages: dict[str, list[memoryview]] = field(default_factory=dict)


def scan(data: bytes) -> McapScan:
    """Walk a whole MCAP file; ValueError when it is not one or is truncated."""
    if data[:8] != MAGIC or data[-8:] != MAGIC:
        raise ValueError("not a complete MCAP file (magic missing at the start or the end)")
    view = memoryview(data)
    result = McapScan()
    schemas: dict[int, Schema] = {}
    topic_of: dict[int, str] = {}
    offset, end = 8, len(data) - 8
    while offset < end:
        op, length = _RECORD.unpack_from(view, offset)
        body, offset = offset + 9, offset + 9 + length
        if offset > end:
            raise ValueError(f"record at byte {body - 9} runs past the end of the file")
        if op == _OP_HEADER:
            profile, _ = _string(view, body)
            if profile != "ros2":
                raise Unsupported(f"profile {profile!r}")
        elif op == _OP_DATA_END:
            return result
        else:
            _record(view, op, body, offset, schemas, topic_of, result)
    raise ValueError("no data-end record: the file is truncated")


def _record(view: memoryview, op: int, body: int, end: int, schemas: dict[int, Schema],
            topic_of: dict[int, str], result: McapScan) -> None:
    if op == _OP_MESSAGE:
        (channel,) = _U16.unpack_from(view, body)
        result.messages[topic_of[channel]].append(view[body + _MESSAGE_HEADER:end])
    elif op == _OP_CHUNK:
        _, _, size, _ = _CHUNK_HEADER.unpack_from(view, body)
        compression, offset = _string(view, body + _CHUNK_HEADER.size)
        if compression:
            raise Unsupported(f"{compression} chunk compression")
        offset += 8  # compressed size: equal to `size` when uncompressed
        chunk_end = offset + size
        while offset < chunk_end:
            inner_op, length = _RECORD.unpack_from(view, offset)
            _record(view, inner_op, offset + 9, offset + 9 + length, schemas, topic_of, result)
            offset += 9 + length
    elif op == _OP_SCHEMA:
        (schema_id,) = _U16.unpack_from(view, body)
        name, offset = _string(view, body + 2)
        encoding, offset = _string(view, offset)
        (length,) = _U32.unpack_from(view, offset)
        schemas[schema_id] = Schema(name, encoding, bytes(view[offset + 4:offset + 4 + length]).decode())
    elif op == _OP_CHANNEL:
        channel, schema_id = struct.unpack_from("<HH", view, body)
        topic, offset = _string(view, body + 4)
        message_encoding, _ = _string(view, offset)
        if message_encoding != "cdr":
            raise Unsupported(f"message encoding {message_encoding!r} on {topic}")
        topic_of[channel] = topic
        result.schemas[topic] = schemas[schema_id]
        result.messages.setdefault(topic, [])


def _string(view: memoryview, offset: int) -> tuple[str, int]:
    (length,) = _U32.unpack_from(view, offset)
    return bytes(view[offset + 4:offset + 4 + length]).decode(), offset + 4 + length
