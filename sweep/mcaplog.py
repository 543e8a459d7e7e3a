"""The project's MCAP topics, their JSON schemas, a validating writer and a reader.

Every topic has a JSON schema (draft 2020-12) in :data:`TOPICS`; messages are JSON on
``json`` channels with ``jsonschema`` schemas, so the files open in the ``mcap`` CLI and in
Foxglove. Numbers that may be non-finite (losses, errors) are written as ``null`` for
NaN/inf, since strict JSON has no NaN. Add a topic with :func:`register_topic`.
"""

from __future__ import annotations

import datetime as dt
import importlib.util
import json
import os
import time
from collections.abc import Iterable, Iterator, Mapping
from typing import Any, Callable

from mcap.decoder import DecoderFactory
from mcap.reader import make_reader
from mcap.records import Schema
from mcap.well_known import MessageEncoding, SchemaEncoding
from mcap.writer import CompressionType, IndexType, Writer

from .jobs import AtomicFile, to_jsonable

__all__ = [
    "INTEGER",
    "INTEGER_MAP",
    "NUMBER",
    "NUMBER_MAP",
    "STRING",
    "TOPICS",
    "McapLog",
    "check_message",
    "format_summary",
    "read",
    "register_topic",
    "schema_name",
    "summary",
]

_DRAFT = "https://json-schema.org/draft/2020-12/schema"

# Building blocks of the schemas. NUMBER admits null: a non-finite value.
STRING = {"type": "string"}
INTEGER = {"type": "integer"}
NUMBER = {"type": ["number", "null"]}
NUMBER_MAP = {"type": "object", "additionalProperties": NUMBER}
INTEGER_MAP = {"type": "object", "additionalProperties": INTEGER}

#: topic -> JSON schema of its messages.
TOPICS: dict[str, dict[str, Any]] = {}


def schema_name(topic: str) -> str:
    """MCAP schema name of a topic: ``/train/epoch`` -> ``cdpr.train.epoch``."""
    return "cdpr" + topic.replace("/", ".")


def register_topic(
    topic: str, description: str, properties: Mapping[str, Mapping[str, Any]]
) -> dict[str, Any]:
    """Define ``topic`` as an object with ``properties`` (all required) and return its schema."""
    if not topic.startswith("/") or topic in TOPICS:
        raise ValueError(f"topic {topic!r} must start with '/' and be new")
    schema = {
        "$schema": _DRAFT,
        "title": schema_name(topic),
        "description": description,
        "type": "object",
        "properties": dict(properties),
        "required": list(properties),
    }
    TOPICS[topic] = schema
    return schema


register_topic(
    "/train/epoch",
    "One training epoch of one model",
    {
        "job_key": STRING,
        "model_id": STRING,
        "epoch": INTEGER,
        "loss": NUMBER,
        "loss_per_variable": NUMBER_MAP,
        "lr": NUMBER,
        "elapsed_s": NUMBER,
    },
)
register_topic(
    "/score/model",
    "Scores of one model on a verification set",
    {
        "model_id": STRING,
        "dataset_id": STRING,
        "metrics": {"type": "object", "additionalProperties": NUMBER_MAP},
        "newton_success": NUMBER,
        "mean_iter": NUMBER,
        "max_iter": INTEGER,
        "predict_us": NUMBER,
    },
)
register_topic(
    "/synth/step",
    "One greedy step of the strategy synthesizer",
    {
        "step": INTEGER,
        "candidate": STRING,
        "newly_solved": INTEGER,
        "cumulative_failures": INTEGER,
        "expected_cost": NUMBER,
    },
)
register_topic(
    "/synth/strategy",
    "The synthesized strategy and its figures on the held-out set",
    {"guesses": {"type": "array", "items": STRING}, "heldout": NUMBER_MAP},
)
register_topic(
    "/data/summary",
    "Summary of a generated dataset",
    {"dataset_id": STRING, "rows": INTEGER, "counts": INTEGER_MAP},
)


_TYPE_CHECKS: dict[str, Callable[[Any], bool]] = {
    "object": lambda v: isinstance(v, dict),
    "array": lambda v: isinstance(v, list),
    "string": lambda v: isinstance(v, str),
    "boolean": lambda v: isinstance(v, bool),
    "null": lambda v: v is None,
    "number": lambda v: isinstance(v, (int, float)) and not isinstance(v, bool),
    "integer": lambda v: (isinstance(v, int) and not isinstance(v, bool))
    or (isinstance(v, float) and v.is_integer()),
}


def _validate(value: Any, schema: Mapping[str, Any], where: str) -> None:
    """Check the subset of JSON Schema the project uses: type, required, properties,
    additionalProperties (as a schema) and items."""
    types = schema.get("type")
    if types is not None:
        types = [types] if isinstance(types, str) else types
        if not any(_TYPE_CHECKS[t](value) for t in types):
            raise ValueError(f"{where}: expected {' or '.join(types)}, got {value!r}")
    if isinstance(value, dict):
        missing = [k for k in schema.get("required", ()) if k not in value]
        if missing:
            raise ValueError(f"{where}: missing required keys {missing}")
        properties = schema.get("properties", {})
        extra = schema.get("additionalProperties")
        for key, item in value.items():
            sub = properties.get(key, extra if isinstance(extra, Mapping) else None)
            if sub is not None:
                _validate(item, sub, f"{where}.{key}")
    if isinstance(value, list) and "items" in schema:
        for i, item in enumerate(value):
            _validate(item, schema["items"], f"{where}[{i}]")


def check_message(topic: str, message: Mapping[str, Any]) -> dict[str, Any]:
    """Validate ``message`` against ``topic``'s schema and return its JSON-native form.

    Raises ``ValueError`` for an unknown topic, a missing key or a wrong type. Keys that the
    schema does not list are allowed.
    """
    if topic not in TOPICS:
        raise ValueError(f"unknown MCAP topic {topic!r}; known: {', '.join(TOPICS)}")
    data = to_jsonable(message)
    _validate(data, TOPICS[topic], topic)
    return data


def _best_compression() -> CompressionType:
    for module, compression in (("zstandard", CompressionType.ZSTD), ("lz4", CompressionType.LZ4)):
        if importlib.util.find_spec(module) is not None:
            return compression
    return CompressionType.NONE


class McapLog:
    """Write validated JSON messages to an MCAP file (chunked, compressed, indexed).

    The file is written under a temporary name and moved to ``path`` by :meth:`close`.
    Used as a context manager it closes on normal exit; on an exception it discards the
    file (a log of a failed run is never published under the final name).

    Parameters
    ----------
    path
        Final file name.
    chunk_size
        Uncompressed bytes per chunk.
    compression
        Chunk compression; default zstd, else lz4, else none, by what is installed.
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        chunk_size: int = 1 << 20,
        compression: CompressionType | None = None,
    ) -> None:
        self._file = AtomicFile(path, "wb")
        self.path = self._file.path
        try:
            self._writer = Writer(
                self._file.file,
                chunk_size=chunk_size,
                compression=_best_compression() if compression is None else compression,
                index_types=IndexType.ALL,
            )
            self._writer.start()
        except BaseException:
            self._file.discard()
            raise
        self._channels: dict[str, int] = {}
        self._sequence: dict[str, int] = {}
        self._open = True

    def _channel(self, topic: str) -> int:
        if topic not in self._channels:
            schema_id = self._writer.register_schema(
                name=schema_name(topic),
                encoding=SchemaEncoding.JSONSchema,
                data=json.dumps(TOPICS[topic]).encode(),
            )
            self._channels[topic] = self._writer.register_channel(
                topic=topic, message_encoding=MessageEncoding.JSON, schema_id=schema_id
            )
            self._sequence[topic] = 0
        return self._channels[topic]

    def write(
        self, topic: str, message: Mapping[str, Any], log_time_ns: int | None = None
    ) -> None:
        """Validate (:func:`check_message`) and append one message; time defaults to now."""
        if not self._open:
            raise ValueError(f"{self.path}: the log is closed")
        data = json.dumps(check_message(topic, message), separators=(",", ":"), allow_nan=False)
        log_time = time.time_ns() if log_time_ns is None else int(log_time_ns)
        channel_id = self._channel(topic)
        self._writer.add_message(
            channel_id,
            log_time=log_time,
            data=data.encode(),
            publish_time=log_time,
            sequence=self._sequence[topic],
        )
        self._sequence[topic] += 1

    def close(self) -> None:
        """Finish the file (summary, indexes) and move it to ``path``."""
        if self._open:
            self._open = False
            self._writer.finish()
            self._file.commit()

    def discard(self) -> None:
        """Abandon the file; nothing appears under ``path``."""
        if self._open:
            self._open = False
            self._file.discard()

    def __enter__(self) -> McapLog:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, *_: object) -> None:
        if exc_type is None:
            self.close()
        else:
            self.discard()


class _JsonDecoderFactory(DecoderFactory):
    def decoder_for(
        self, message_encoding: str, schema: Schema | None
    ) -> Callable[[bytes], Any] | None:
        return json.loads if message_encoding == MessageEncoding.JSON else None


def read(
    path: str | os.PathLike[str], topics: str | Iterable[str] | None = None
) -> Iterator[tuple[str, dict[str, Any], int]]:
    """Yield ``(topic, message, log_time_ns)`` in log-time order, optionally for ``topics``."""
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[_JsonDecoderFactory()])
        for _, channel, message, decoded in reader.iter_decoded_messages(topics=topics):
            yield channel.topic, decoded, message.log_time


def _iso(ns: int | None) -> str | None:
    if ns is None:
        return None
    start = dt.datetime.fromtimestamp(0, dt.timezone.utc)
    return (start + dt.timedelta(microseconds=ns // 1000)).isoformat()


def summary(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Topics, message counts and time range of an MCAP file.

    Uses the file's statistics record when present, else scans the messages. Returns a dict
    with ``path``, ``library``, ``messages``, ``start_ns``, ``end_ns``, ``start``, ``end``
    (ISO 8601, UTC), ``duration_s`` and ``topics``: ``{topic: {"messages", "schema",
    "encoding"}}``.
    """
    topics: dict[str, dict[str, Any]] = {}

    def add(topic: str, schema: str, encoding: str, count: int) -> None:
        entry = topics.setdefault(topic, {"messages": 0, "schema": schema, "encoding": encoding})
        entry["messages"] += count

    with open(path, "rb") as f:
        reader = make_reader(f)
        library = reader.get_header().library
        info = reader.get_summary()
        if info is not None and info.statistics is not None:
            stats = info.statistics
            for channel_id, channel in info.channels.items():
                schema = info.schemas.get(channel.schema_id)
                add(
                    channel.topic,
                    schema.name if schema else "",
                    channel.message_encoding,
                    stats.channel_message_counts.get(channel_id, 0),
                )
            total = stats.message_count
            start = stats.message_start_time if total else None
            end = stats.message_end_time if total else None
        else:
            total, start, end = 0, None, None
            for schema, channel, message in reader.iter_messages(log_time_order=False):
                add(channel.topic, schema.name if schema else "", channel.message_encoding, 1)
                total += 1
                start = message.log_time if start is None else min(start, message.log_time)
                end = message.log_time if end is None else max(end, message.log_time)
    return {
        "path": os.fspath(path),
        "library": library,
        "messages": total,
        "start_ns": start,
        "end_ns": end,
        "start": _iso(start),
        "end": _iso(end),
        "duration_s": None if start is None else (end - start) / 1e9,
        "topics": dict(sorted(topics.items())),
    }


def format_summary(info: Mapping[str, Any]) -> str:
    """Human-readable text of a :func:`summary` (for ``cdpr mcap summary FILE``)."""
    lines = [
        f"file:      {info['path']}",
        f"library:   {info['library']}",
        f"messages:  {info['messages']}",
    ]
    if info["start_ns"] is not None:
        lines += [
            f"start:     {info['start']}  ({info['start_ns']} ns)",
            f"end:       {info['end']}  ({info['end_ns']} ns)",
            f"duration:  {info['duration_s']:.3f} s",
        ]
    lines.append(f"topics:    {len(info['topics'])}")
    width = max((len(t) for t in info["topics"]), default=0)
    for topic, entry in info["topics"].items():
        lines.append(
            f"  {topic:<{width}}  {entry['messages']:>8} msgs  "
            f"{entry['schema']} ({entry['encoding']})"
        )
    return "\n".join(lines)
