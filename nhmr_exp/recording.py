"""MCAP recording of simulation runs (the only module of :mod:`nhmr_exp` that knows MCAP).

A simulation run produces a uniform time vector ``time_s`` [s] (float64, starting at 0)
and a few *signal families*, each stored as one MCAP channel (topic), by default with a JSON Schema
(``schema_encoding="jsonschema"``) and JSON messages (``message_encoding="json"``), so the
files open directly in Foxglove. Every sample ``i`` of a family becomes one message::

    {"t":0.001,"x":0.25,"y":-1.5e-7,"theta":null,...}

* ``t`` is the simulation time in seconds, float64;
* every field is a float64 written as the shortest decimal text that reads back as the same
  double (orjson's Ryu formatting; round-trips exactly, ``-0.0`` and subnormals included);
  non-finite values (NaN, +inf, -inf) are written as JSON ``null`` and read back as NaN;
* ``log_time`` and ``publish_time`` are the simulation time in integer nanoseconds,
  ``round(t * 1e9)`` -- never wall-clock time;
* ``sequence`` is the global (pre-decimation) sample index, modulo 2**32.

With ``encoding="cdr"`` (config ``log.encoding=cdr``) the channels are ROS 2 ones instead:
schema encoding ``ros2msg`` (``float64 t`` then a ``float64`` per field), message encoding
``cdr`` (the 4-byte little-endian CDR header, then the values, bit for bit: NaN and infinities
kept). Foxglove opens both; CDR costs ~4x less to write and is smaller (docs/performance.md).

Chunks are zstd-compressed (level :data:`ZSTD_LEVEL`, :data:`ZSTD_LEVEL_CDR` for CDR), or stored
as they are with ``compression="none"`` (``log.compression``). :class:`RunWriter` closes and flushes
the current chunk after every :meth:`RunWriter.write_block`, so a run killed with SIGKILL loses at most the block in
progress; :func:`read_run` and :func:`summarize` recover everything before it from files
without a summary/footer.

Writing encodes each block at once (:mod:`nhmr_exp.mcap_encode`: orjson and a compiled
pass). Reading a complete file written here goes through a compiled fast path of the same
module; everything else (truncated files, other writers' JSON) through ``mcap``'s readers and
``json``, with the same result.
"""

from __future__ import annotations

import json
import math
import os
import re
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable

import numpy as np
from mcap.reader import SeekingReader
from mcap.opcode import Opcode
from mcap.records import Channel, Chunk, ChunkIndex, Header, Message, MessageIndex, Metadata, Schema, Statistics
from mcap.stream_reader import StreamReader, breakup_chunk
from mcap.writer import LIBRARY_IDENTIFIER, CompressionType, IndexType, Writer

from nhmr_exp.mcap_encode import Layout

__all__ = [
    "CDR_MESSAGE_ENCODING",
    "CDR_SCHEMA_ENCODING",
    "COMPRESSIONS",
    "ENCODINGS",
    "MESSAGE_ENCODING",
    "SCHEMA_ENCODING",
    "NotAnMcapFile",
    "RunLog",
    "RunWriter",
    "read_run",
    "summarize",
]

SCHEMA_ENCODING = "jsonschema"
MESSAGE_ENCODING = "json"
#: ``log.encoding=cdr``: ROS 2 message definitions and CDR payloads (Foxglove reads them natively)
CDR_SCHEMA_ENCODING = "ros2msg"
CDR_MESSAGE_ENCODING = "cdr"
#: RunWriter's ``encoding`` values
ENCODINGS = ("json", "cdr")
#: chunk compressions (``RunWriter(compression=)``, ``log.compression``)
COMPRESSIONS = ("zstd", "none")

#: The 8-byte magic that starts (and ends) every MCAP file.
_MCAP_MAGIC = b"\x89MCAP0\r\n"
#: ``library`` string written to the MCAP header.
_LIBRARY = f"nhmr_exp.recording; {LIBRARY_IDENTIFIER}"
#: Largest simulation time [s] whose nanosecond count fits in a signed 64-bit integer.
_MAX_TIME_S = (2**63 - 1) / 1e9

class _PackedMessageIndex(MessageIndex):
    """A MessageIndex record whose ``records`` is a list of ``(n, 2)`` little-endian uint64
    arrays of (log time, offset) pairs, one per block, serialised in one write (same bytes
    as mcap's own ``MessageIndex.write`` of the pairs)."""

    def write(self, stream) -> None:
        pairs = np.concatenate(self.records) if self.records else np.empty((0, 2), "<u8")
        stream.start_record(Opcode.MESSAGE_INDEX)
        stream.write2(self.channel_id)
        stream.write4(pairs.shape[0] * 16)
        stream.write(pairs.astype("<u8", copy=False).tobytes())
        stream.finish_record()


#: zstd level of the chunks. Level 1 is ~2x faster than mcap's default (3) on our JSON and,
#: measured on run data, compresses it about as well (docs/performance.md).
ZSTD_LEVEL = 1
#: zstd level of CDR chunks: binary float64 compresses ~2x at any level; measured on run data,
#: -1 is ~30 % faster than 1 for 3 % more bytes (JSON text at -1 would grow by 55 %)
ZSTD_LEVEL_CDR = -1


class _ChunkWriter(Writer):
    """mcap's ``Writer``, finishing chunks with a reusable zstd compressor at
    :data:`ZSTD_LEVEL` instead of ``zstandard.compress`` at its default level (uncompressed
    chunks, ``compression=CompressionType.NONE``, take the same path).

    The override re-implements mcap 1.x's private ``__finalize_chunk`` (same records, same
    order); if this mcap does not have the private attributes it uses, the base method runs
    and chunks are compressed at mcap's level.
    """

    _ATTRS = ("_Writer__chunk_builder", "_Writer__statistics", "_Writer__compression",
              "_Writer__enable_crcs", "_Writer__record_builder", "_Writer__stream",
              "_Writer__index_types", "_Writer__chunk_indices", "_Writer__flush")

    def __init__(self, *args, zstd_level: int | None = None, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self._own_chunks = hasattr(Writer, "_Writer__finalize_chunk") and all(
            hasattr(self, a) for a in self._ATTRS)
        if self._own_chunks:
            import zstandard

            self._zstd = zstandard.ZstdCompressor(level=ZSTD_LEVEL if zstd_level is None else zstd_level)

    def _Writer__finalize_chunk(self) -> None:  # overrides the name-mangled private method
        if not getattr(self, "_own_chunks", False) \
                or self._Writer__compression not in (CompressionType.ZSTD, CompressionType.NONE):
            return Writer._Writer__finalize_chunk(self)
        cb = self._Writer__chunk_builder
        if not cb or cb.num_messages == 0:
            return None
        self._Writer__statistics.chunk_count += 1
        chunk_data = cb.end()
        zstd = self._Writer__compression == CompressionType.ZSTD
        compressed = self._zstd.compress(chunk_data) if zstd else chunk_data
        chunk = Chunk(
            compression="zstd" if zstd else "",
            data=compressed,
            message_start_time=cb.message_start_time,
            message_end_time=cb.message_end_time,
            uncompressed_crc=zlib.crc32(chunk_data) if self._Writer__enable_crcs else 0,
            uncompressed_size=len(chunk_data),
        )
        rb = self._Writer__record_builder
        self._Writer__flush()
        chunk_start_offset = self._Writer__stream.tell()
        chunk.write(rb)
        chunk_size = rb.count
        chunk_index = ChunkIndex(
            message_start_time=chunk.message_start_time,
            message_end_time=chunk.message_end_time,
            chunk_start_offset=chunk_start_offset,
            chunk_length=chunk_size,
            message_index_offsets={},
            message_index_length=0,
            compression=chunk.compression,
            compressed_size=len(compressed),
            uncompressed_size=chunk.uncompressed_size,
        )
        self._Writer__flush()
        message_index_start_offset = self._Writer__stream.tell()
        if self._Writer__index_types & IndexType.MESSAGE:
            for cid, index in cb.message_indices.items():
                chunk_index.message_index_offsets[cid] = message_index_start_offset + rb.count
                index.write(rb)
        chunk_index.message_index_length = rb.count
        self._Writer__flush()
        self._Writer__chunk_indices.append(chunk_index)
        cb.reset()
        return None


class NotAnMcapFile(ValueError):
    """Raised when a file is empty or does not start with the MCAP magic bytes."""


def _schema_name(topic: str) -> str:
    return topic.lstrip("/") or topic


def _json_schema(topic: str, fields: list[str]) -> bytes:
    properties: dict[str, Any] = {
        "t": {"type": "number", "description": "simulation time [s]"}
    }
    for name in fields:
        properties[name] = {
            "type": ["number", "null"],
            "description": "float64 sample; null where the value is NaN or infinite",
        }
    schema = {
        "title": _schema_name(topic),
        "description": f"Signal family {topic} of an nhmr_exp simulation run, one message "
        "per sample.",
        "type": "object",
        "properties": properties,
        "required": ["t", *fields],
    }
    return json.dumps(schema).encode("utf-8")


#: a ROS 2 field name: lower case, digits and single underscores, starting with a letter
_ROS2_FIELD = re.compile(r"^[a-z](?:_?[a-z0-9])*$")


def _ros2_type_name(topic: str) -> str:
    """``/state`` -> ``nhmr_exp/msg/State`` (a ROS 2 message type name for the schema)."""
    parts = [p for p in re.split(r"[^A-Za-z0-9]+", topic) if p]
    name = "".join(p[:1].upper() + p[1:] for p in parts)
    if not name or not name[0].isalpha():
        name = "Signal" + name
    return f"nhmr_exp/msg/{name}"


def _ros2msg_schema(topic: str, fields: list[str]) -> bytes:
    # the topic quoted as JSON: a line break in it cannot end the comment
    lines = [f"# Signal family {json.dumps(topic)} of an nhmr_exp simulation run, one message per sample.",
             "float64 t  # simulation time [s]"]
    lines += [f"float64 {name}" for name in fields]
    return ("\n".join(lines) + "\n").encode("utf-8")


def _ros2msg_fields(text: bytes) -> list[str] | None:
    """Field names after ``t`` of a ROS 2 definition made only of ``float64`` fields with ``t``
    first (what RunWriter writes), else None."""
    try:
        lines = text.decode("utf-8").splitlines()
    except UnicodeDecodeError:
        return None
    names = []
    for line in lines:
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        parts = line.split()
        if len(parts) != 2 or parts[0] != "float64" or not _ROS2_FIELD.match(parts[1]):
            return None
        names.append(parts[1])
    if not names or names[0] != "t" or len(set(names)) != len(names):
        return None
    return names[1:]


def _check_str_dict(name: str, data: dict[str, str]) -> dict[str, str]:
    if not isinstance(name, str):
        raise TypeError(f"metadata name must be a str, got {type(name).__name__}")
    if not isinstance(data, dict):
        raise TypeError(f"metadata {name!r} must be a dict[str, str], got {type(data).__name__}")
    for key, value in data.items():
        if not isinstance(key, str) or not isinstance(value, str):
            raise TypeError(
                f"metadata {name!r}: keys and values must be str, got {key!r}: {value!r}"
            )
    return dict(data)


class RunWriter:
    """Streams a run's time series to an MCAP file (one JSON-schema channel per signal family).

    The file is created (truncated) immediately; the header and the initial ``metadata``
    records are written and flushed at construction so that they survive a crash. Use as a
    context manager, or call :meth:`close` yourself.

    Parameters
    ----------
    path : str or os.PathLike
        Output ``.mcap`` file. Parent directories must exist.
    channels : dict[str, list[str]]
        Signal families: topic (e.g. ``"/state"``) -> ordered field names (e.g.
        ``["x", "y", "theta"]``). Field names must be unique per topic and must not be
        ``"t"`` (reserved for the simulation time).
    metadata : dict[str, dict[str, str]], optional
        Metadata records (name -> string key/values) written right at open time.
    decimation : int, default 1
        Keep every ``decimation``-th sample, counted globally across blocks (sample 0 is
        always kept).
    profile : str, default ""
        MCAP header profile.
    chunk_size : int, default 262144
        Maximum uncompressed chunk size [bytes]; a chunk is additionally closed after every
        block.
    encoding : {"json", "cdr"}, default "json"
        ``"json"``: JSON-schema channels, messages ``{"t": <s>, <field>: <value or null>,
        ...}``. ``"cdr"``: ROS 2 channels (schema encoding ``ros2msg``, a definition of
        ``float64`` fields ``t`` then the fields; message encoding ``cdr``), each message
        the 4-byte little-endian CDR header and the float64 values, bit for bit (NaN and
        infinities kept); field names must then be ROS 2 names (lower case, digits, single
        underscores). Both open in Foxglove; ``"cdr"`` is ~10x cheaper to write and smaller.
    compression : {"zstd", "none"}, default "zstd"
        Chunk compression. ``"none"`` writes the records as they are (MCAP's empty
        compression): with CDR float64 payloads in the one-channel layout (``log=fast``) zstd
        saves 12 % of the bytes for ~40-50 % of the writing time; JSON text shrinks ~3x.

    Notes
    -----
    ``log_time`` and ``publish_time`` are ``round(t * 1e9)`` [ns] of simulation time. Within
    a block, messages are interleaved sample by sample in the order of ``channels``.
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        *,
        channels: dict[str, list[str]],
        metadata: dict[str, dict[str, str]] | None = None,
        decimation: int = 1,
        profile: str = "",
        chunk_size: int = 256 * 1024,
        encoding: str = "json",
        compression: str = "zstd",
    ) -> None:
        if encoding not in ENCODINGS:
            raise ValueError(f"encoding={encoding!r}: must be one of {', '.join(ENCODINGS)}")
        if compression not in COMPRESSIONS:
            raise ValueError(f"compression={compression!r}: must be one of {', '.join(COMPRESSIONS)}")
        if not isinstance(channels, dict) or not channels:
            raise ValueError("channels must be a non-empty dict {topic: [field, ...]}")
        specs: list[tuple[str, list[str]]] = []
        for topic, fields in channels.items():
            if not isinstance(topic, str) or not topic:
                raise ValueError(f"channel topic must be a non-empty str, got {topic!r}")
            if isinstance(fields, str):
                raise TypeError(f"fields of {topic!r} must be a list of str, not a str")
            fields = list(fields)
            if not all(isinstance(f, str) and f for f in fields):
                raise ValueError(f"fields of {topic!r} must be non-empty str: {fields!r}")
            if len(set(fields)) != len(fields):
                raise ValueError(f"duplicate field names in {topic!r}: {fields!r}")
            if "t" in fields:
                raise ValueError(f"field name 't' is reserved for the time (topic {topic!r})")
            if encoding == "cdr":
                bad = [f for f in fields if not _ROS2_FIELD.match(f)]
                if bad:
                    raise ValueError(f"fields of {topic!r} {bad!r}: encoding='cdr' needs ROS 2 field "
                                     "names (lower case letters, digits, single underscores, "
                                     "starting with a letter)")
            specs.append((topic, fields))
        if isinstance(decimation, bool) or not isinstance(decimation, (int, np.integer)):
            raise TypeError(f"decimation must be an int, got {decimation!r}")
        if decimation < 1:
            raise ValueError(f"decimation must be >= 1, got {decimation}")
        if chunk_size <= 0:
            raise ValueError(f"chunk_size must be > 0, got {chunk_size}")
        initial_metadata = [
            (name, _check_str_dict(name, data)) for name, data in (metadata or {}).items()
        ]

        self._path = Path(path)
        self._encoding = encoding
        self._decimation = int(decimation)
        self._samples_seen = 0  # global sample counter (before decimation)
        self._messages_written = 0
        self._closed = False
        # mcap's Writer only opens (and closes) the file itself for a ``str`` path; a
        # pathlib.Path would be taken for a stream. Open it here and own it.
        self._file = open(self._path, "wb")
        try:
            self._writer = _ChunkWriter(
                self._file,
                zstd_level=ZSTD_LEVEL_CDR if encoding == "cdr" else ZSTD_LEVEL,
                chunk_size=int(chunk_size),
                compression=CompressionType.ZSTD if compression == "zstd" else CompressionType.NONE,
                index_types=IndexType.ALL,
                repeat_channels=True,
                repeat_schemas=True,
                use_chunking=True,
                use_statistics=True,
                use_summary_offsets=True,
                enable_crcs=True,
            )
            self._writer.start(profile=profile, library=_LIBRARY)
            # (topic, fields, channel id)
            self._channels: list[tuple[str, list[str], int]] = []
            cdr = encoding == "cdr"
            type_names: set[str] = set()
            for topic, fields in specs:
                name = _ros2_type_name(topic) if cdr else _schema_name(topic)
                if cdr:  # /a_b, /aB and /a/b would share a ROS 2 type name: keep each unique
                    base, k = name, 2
                    while name in type_names:
                        name, k = f"{base}{k}", k + 1
                    type_names.add(name)
                schema_id = self._writer.register_schema(
                    name=name,
                    encoding=CDR_SCHEMA_ENCODING if cdr else SCHEMA_ENCODING,
                    data=_ros2msg_schema(topic, fields) if cdr else _json_schema(topic, fields),
                )
                channel_id = self._writer.register_channel(
                    topic=topic,
                    message_encoding=CDR_MESSAGE_ENCODING if cdr else MESSAGE_ENCODING,
                    schema_id=schema_id,
                    metadata={"decimation": str(self._decimation)},
                )
                self._channels.append((topic, fields, channel_id))
            self._layout = Layout([(cid, fields) for _t, fields, cid in self._channels])
            # Schema and channel records live in the chunk builder until the first chunk
            # with messages is written; metadata records go straight to the data section.
            for name, data in initial_metadata:
                self._writer.add_metadata(name, data)
            self._writer.flush()
        except BaseException:
            self._closed = True
            self._file.close()
            raise

    # ------------------------------------------------------------------ properties
    @property
    def messages_written(self) -> int:
        """int : Number of messages written so far, summed over all channels."""
        return self._messages_written

    @property
    def path(self) -> Path:
        """pathlib.Path : The output file."""
        return self._path

    # ------------------------------------------------------------------ writing
    def write_block(self, time_s: np.ndarray, data: dict[str, dict[str, np.ndarray]]) -> None:
        """Write samples ``time_s[i]`` for every channel.

        Called repeatedly with consecutive blocks (the simulation streams about one second of
        simulated time per call). Decimation keeps every ``decimation``-th sample counted
        globally across blocks (sample 0 always kept). After each block the current chunk is
        closed and flushed to disk, so that a SIGKILL loses at most the block in progress.

        Parameters
        ----------
        time_s : numpy.ndarray
            1-D simulation times [s] of the block's samples (finite, >= 0).
        data : dict[str, dict[str, numpy.ndarray]]
            ``data[topic][field]`` is a 1-D float array with the same length as ``time_s``,
            for every topic and field declared in ``channels`` (and no others). Values may be
            NaN or +-inf; JSON writes them as ``null``, CDR as they are.

        Raises
        ------
        ValueError
            On missing/unknown topics or fields, wrong shapes, or invalid times.
        RuntimeError
            If the writer is closed.
        """
        if self._closed:
            raise RuntimeError(f"RunWriter for {self._path} is closed")
        t = np.asarray(time_s, dtype=np.float64)
        if t.ndim != 1:
            raise ValueError(f"time_s must be 1-D, got shape {t.shape}")
        n = t.shape[0]
        if set(data) != {topic for topic, *_ in self._channels}:
            expected = {topic for topic, *_ in self._channels}
            raise ValueError(
                f"data topics mismatch: missing {sorted(expected - set(data))}, "
                f"unknown {sorted(set(data) - expected)}"
            )
        arrays: list[list[np.ndarray]] = []
        for topic, fields, _cid in self._channels:
            block = data[topic]
            if set(block) != set(fields):
                raise ValueError(
                    f"{topic}: fields mismatch: missing {sorted(set(fields) - set(block))}, "
                    f"unknown {sorted(set(block) - set(fields))}"
                )
            cols = []
            for name in fields:
                col = np.asarray(block[name], dtype=np.float64)
                if col.shape != (n,):
                    raise ValueError(
                        f"{topic}/{name}: expected shape ({n},) like time_s, got {col.shape}"
                    )
                cols.append(col)
            arrays.append(cols)
        if n and not (np.all(np.isfinite(t)) and t.min() >= 0.0 and t.max() <= _MAX_TIME_S):
            raise ValueError("time_s must be finite, >= 0 and < 9.2e9 s")

        # Global decimation: keep global sample indices that are multiples of `decimation`.
        start = self._samples_seen
        self._samples_seen += n
        first = (-start) % self._decimation
        if first >= n:
            return
        keep = slice(first, n, self._decimation)
        t_kept = t[keep]
        m = t_kept.shape[0]
        log_times = np.rint(t_kept * 1e9).astype(np.int64)
        sequences = np.arange(start + first, start + n, self._decimation, dtype=np.int64) & 0xFFFFFFFF
        # per channel one (samples, 1 + fields) array: time, then the fields in schema order
        columns = []
        for cols in arrays:
            mat = np.empty((m, 1 + len(cols)))
            mat[:, 0] = t_kept
            for j, col in enumerate(cols):
                mat[:, j + 1] = col[keep]
            columns.append(mat)
        self._append_records(columns, sequences, log_times)
        self._messages_written += m * len(columns)
        # Finish the current chunk, write it (and its message indexes) and flush the file.
        self._writer.flush()

    def _internals(self):
        """(chunk builder, statistics, chunk record builder) of mcap's Writer, or None."""
        cb = getattr(self._writer, "_Writer__chunk_builder", None)
        stats = getattr(self._writer, "_Writer__statistics", None)
        rb = getattr(cb, "record_writer", None)
        if cb is None or stats is None or rb is None or not hasattr(cb, "message_indices"):
            return None
        return cb, stats, rb

    def _append_records(self, columns, sequences, log_times) -> None:
        """Append a block's Message records to the open chunk in one write.

        Does what ``Writer.add_message`` does per message (the record, the chunk's message
        index, the file statistics) for the whole block at once; the records themselves come
        from :func:`nhmr_exp.mcap_encode.encode_block`. mcap's per-message path costs ~4 us
        a message, most of the logging time. Relies on the attributes of mcap 1.x's
        ``Writer``/``ChunkBuilder``; without them (another mcap version) the same messages go
        through ``add_message``. The round-trip and summary tests read the result back with
        mcap's own readers.
        """
        from nhmr_exp.mcap_encode import encode_block, encode_block_cdr

        w = self._writer
        internals = self._internals()
        base = internals[2].count if internals else 0
        encode = encode_block_cdr if self._encoding == "cdr" else encode_block
        records, offsets = encode(self._layout, columns, sequences, log_times, base)
        if internals is None:
            starts = offsets.T.ravel() - base  # records are laid out sample by sample
            ends = np.append(starts[1:], records.shape[0])
            buf = records.tobytes()
            n_ch = offsets.shape[0]
            for k, (a, b) in enumerate(zip(starts.tolist(), ends.tolist())):
                i, c = divmod(k, n_ch)
                lt = int(log_times[i])
                w.add_message(int(self._layout.channel_ids[c]), lt, buf[a + 31:b], lt,
                              int(sequences[i]))
            return
        cb, stats, rb = internals
        rb.write(memoryview(records))
        t0, t1 = int(log_times.min()), int(log_times.max())
        if cb.num_messages == 0:
            cb.message_start_time = t0
        else:
            cb.message_start_time = min(cb.message_start_time, t0)
        cb.message_end_time = max(cb.message_end_time, t1)
        n_msgs = offsets.size
        cb.num_messages += n_msgs
        for c, cid in enumerate(self._layout.channel_ids.tolist()):
            pairs = np.empty((offsets.shape[1], 2), dtype="<u8")
            pairs[:, 0] = log_times
            pairs[:, 1] = offsets[c]
            if not cb.message_indices.get(cid):
                cb.message_indices[cid] = _PackedMessageIndex(channel_id=cid, records=[])
            cb.message_indices[cid].records.append(pairs)
            stats.channel_message_counts[cid] += offsets.shape[1]
        if stats.message_count == 0:
            stats.message_start_time = t0
        else:
            stats.message_start_time = min(stats.message_start_time, t0)
        stats.message_end_time = max(stats.message_end_time, t1)
        stats.message_count += n_msgs

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        """Add a metadata record (e.g. a final status) and flush it to disk.

        Parameters
        ----------
        name : str
            Record name. Several records may share a name; readers merge them in file order
            (later keys win).
        data : dict[str, str]
            String key/values.

        Raises
        ------
        TypeError
            If keys or values are not str.
        RuntimeError
            If the writer is closed.
        """
        if self._closed:
            raise RuntimeError(f"RunWriter for {self._path} is closed")
        self._writer.add_metadata(name, _check_str_dict(name, data))
        self._writer.flush()

    def close(self) -> None:
        """Finish the MCAP file (summary, footer) and close it. Idempotent."""
        if self._closed:
            return
        self._closed = True
        try:
            self._writer.finish()
            self._file.flush()
        finally:
            self._file.close()

    def __enter__(self) -> "RunWriter":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        self.close()

    def __repr__(self) -> str:
        state = "closed" if self._closed else "open"
        return f"RunWriter({str(self._path)!r}, {state}, messages_written={self._messages_written})"


# ====================================================================== reading


@dataclass
class RunLog:
    """A run read back from an MCAP file.

    Attributes
    ----------
    path : pathlib.Path
        The file.
    metadata : dict[str, dict[str, str]]
        Metadata records by name (records with the same name are merged, later keys win).
    channels : dict[str, dict[str, numpy.ndarray]]
        topic -> ``{"t": times [s], field: float64 values (NaN where null), ...}``, in
        schema field order.
    complete : bool
        True iff the file has a valid summary/footer (the writer finished) and every chunk
        was readable.
    note : str
        ``""``, or a human-readable reason why the file is incomplete.
    """

    path: Path
    metadata: dict[str, dict[str, str]]
    channels: dict[str, dict[str, np.ndarray]]
    complete: bool
    note: str = ""

    def signals(self) -> dict[str, np.ndarray]:
        """Flat ``{"time": t [s], field: values, ...}`` merged over all channels.

        All channels share timestamps. If their lengths differ (a truncated file cut
        mid-block), every array is truncated to the shortest. A field name that is already
        taken (by ``"time"`` or an earlier channel) is qualified as ``"<topic>/<field>"``.
        Arrays are views into :attr:`channels`.

        Raises
        ------
        ValueError
            If the channels' timestamps differ.
        """
        if not self.channels:
            return {"time": np.empty(0)}
        n = min(len(ch["t"]) for ch in self.channels.values())
        items = list(self.channels.items())
        first_topic, first = items[0]
        time = first["t"][:n]
        out: dict[str, np.ndarray] = {"time": time}
        for topic, ch in items:
            if not np.array_equal(ch["t"][:n], time):
                raise ValueError(
                    f"{self.path}: channels {first_topic} and {topic} do not share timestamps"
                )
            for name, values in ch.items():
                if name == "t":
                    continue
                key = name if name not in out else f"{topic}/{name}"
                out[key] = values[:n]
        return out

    def message_counts(self) -> dict[str, int]:
        """Number of messages read per topic."""
        return {topic: int(len(ch["t"])) for topic, ch in self.channels.items()}


@dataclass
class _Scan:
    """Raw content of an MCAP file, as far as it could be read."""

    profile: str = ""
    library: str = ""
    metadata: list[tuple[str, dict[str, str]]] = field(default_factory=list)
    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)
    data: dict[int, list[bytes]] = field(default_factory=dict)
    log_times: dict[int, list[int]] = field(default_factory=dict)
    counts: dict[int, int] = field(default_factory=dict)
    start_ns: int | None = None
    end_ns: int | None = None
    complete: bool = False
    note: str = ""


#: Footer record (opcode, length, summary_start, summary_offset_start, summary_crc) + magic.
_FOOTER_TAIL = 1 + 8 + 8 + 8 + 4 + len(_MCAP_MAGIC)


def _check_magic(f, path: Path) -> tuple[int, bool]:
    """Return (file size, whether the file ends with a footer record and the magic).

    Raises NotAnMcapFile if the file is empty or does not start with the MCAP magic.
    """
    f.seek(0)
    head = f.read(len(_MCAP_MAGIC))
    size = f.seek(0, os.SEEK_END)
    if not head:
        raise NotAnMcapFile(f"{path}: empty file, not an MCAP file")
    if head != _MCAP_MAGIC:
        raise NotAnMcapFile(f"{path}: not an MCAP file (missing MCAP magic bytes)")
    has_footer = False
    if size >= len(_MCAP_MAGIC) + _FOOTER_TAIL:
        f.seek(size - _FOOTER_TAIL)
        tail = f.read(_FOOTER_TAIL)
        has_footer = (
            tail[0] == 0x02  # Opcode.FOOTER
            and int.from_bytes(tail[1:9], "little") == 20
            and tail[-len(_MCAP_MAGIC):] == _MCAP_MAGIC
        )
    f.seek(0)
    return size, has_footer


def _error_name(exc: BaseException) -> str:
    cls = type(exc)
    name = cls.__qualname__
    if cls.__module__ != "builtins":
        name = f"{cls.__module__}.{name}"
    text = str(exc)
    return f"{name}: {text}" if text else name


def _scan_seeking(f, scan: _Scan, with_messages: bool, keep_data: bool) -> bool:
    """Read via the summary section. Return False if the file has no usable summary."""
    reader = SeekingReader(f, validate_crcs=True)
    summary = reader.get_summary()
    if summary is None:
        return False
    header = reader.get_header()
    scan.profile, scan.library = header.profile, header.library
    scan.schemas = dict(summary.schemas)
    scan.channels = dict(summary.channels)
    scan.metadata = [(m.name, dict(m.metadata)) for m in reader.iter_metadata()]
    stats = summary.statistics
    if with_messages or stats is None:
        for _schema, _channel, message in reader.iter_messages(log_time_order=False):
            _add_message(scan, message, keep_data)
    else:
        scan.counts = {cid: int(n) for cid, n in stats.channel_message_counts.items()}
        if stats.message_count:
            scan.start_ns = stats.message_start_time
            scan.end_ns = stats.message_end_time
    scan.complete = True
    return True


def _add_message(scan: _Scan, message: Message, keep_data: bool) -> None:
    cid = message.channel_id
    scan.counts[cid] = scan.counts.get(cid, 0) + 1
    lt = message.log_time
    if scan.start_ns is None or lt < scan.start_ns:
        scan.start_ns = lt
    if scan.end_ns is None or lt > scan.end_ns:
        scan.end_ns = lt
    if keep_data:
        if cid not in scan.data:
            scan.data[cid] = []
            scan.log_times[cid] = []
        scan.data[cid].append(message.data)
        scan.log_times[cid].append(lt)


def _handle_record(scan: _Scan, record: Any, keep_data: bool) -> None:
    if isinstance(record, Message):
        _add_message(scan, record, keep_data)
    elif isinstance(record, Schema):
        scan.schemas[record.id] = record
    elif isinstance(record, Channel):
        scan.channels[record.id] = record
    elif isinstance(record, Metadata):
        scan.metadata.append((record.name, dict(record.metadata)))
    elif isinstance(record, Header):
        scan.profile, scan.library = record.profile, record.library


def _scan_stream(f, size: int, scan: _Scan, keep_data: bool) -> None:
    """Read the file linearly, keeping everything up to the first unreadable record."""
    f.seek(0)
    reader = StreamReader(f, emit_chunks=True, validate_crcs=False)
    chunks = 0
    skipped: list[str] = []
    error: BaseException | None = None
    try:
        for record in reader.records:
            if isinstance(record, Chunk):
                try:
                    inner = breakup_chunk(record, validate_crc=True)
                except Exception as exc:  # corrupt chunk with intact framing: skip it
                    skipped.append(_error_name(exc))
                    continue
                chunks += 1
                for sub in inner:
                    _handle_record(scan, sub, keep_data)
            elif not isinstance(record, Statistics):
                _handle_record(scan, record, keep_data)
    except Exception as exc:  # EndOfFile, struct.error, zstd errors, ... at the cut
        error = exc
    n_messages = sum(scan.counts.values())
    reasons = []
    if error is not None:
        detail = _error_name(error)
        reasons.append(
            "no valid MCAP summary/footer (writer did not finish, e.g. the run was killed); "
            f"data stops at byte {min(f.tell(), size)} of {size} ({detail})"
        )
    if skipped:
        reasons.append(f"{len(skipped)} unreadable chunk(s) skipped ({skipped[0]})")
    scan.complete = not reasons
    if reasons:
        scan.note = "; ".join(reasons) + (
            f"; recovered {n_messages} messages from {chunks} complete chunk(s) "
            f"and {len(scan.metadata)} metadata record(s)"
        )


def _scan(path: Path, *, with_messages: bool, keep_data: bool) -> _Scan:
    with open(path, "rb") as f:
        size, has_footer = _check_magic(f, path)
        # Only trust the seeking reader when the file visibly ends with a footer: on a
        # truncated file it would interpret arbitrary bytes as a record header.
        if has_footer:
            try:
                scan = _Scan()
                if _scan_seeking(f, scan, with_messages, keep_data):
                    return scan
            except Exception:
                pass  # invalid summary or a corrupt chunk: read linearly instead
        scan = _Scan()
        _scan_stream(f, size, scan, keep_data)
        return scan


def _merged_metadata(records: Iterable[tuple[str, dict[str, str]]]) -> dict[str, dict[str, str]]:
    out: dict[str, dict[str, str]] = {}
    for name, data in records:
        out.setdefault(name, {}).update(data)
    return out


def _schema_fields(schema: Schema | None) -> list[str] | None:
    """Field names (after ``t``) of a JSON schema or of a ROS 2 definition written by
    RunWriter, else None."""
    if schema is not None and schema.encoding == CDR_SCHEMA_ENCODING:
        return _ros2msg_fields(schema.data)
    if schema is None or schema.encoding != SCHEMA_ENCODING:
        return None
    try:
        props = json.loads(schema.data).get("properties")
    except (ValueError, AttributeError):
        return None
    if not isinstance(props, dict):
        return None
    return [name for name in props if name != "t"]


def _decode_all(datas: list[bytes]) -> list[dict]:
    """Decode JSON messages (one json.loads for the whole batch when possible)."""
    try:
        decoded = json.loads(b"[" + b",".join(datas) + b"]")
    except ValueError:
        decoded = []
        for d in datas:
            try:
                decoded.append(json.loads(d))
            except ValueError:
                decoded.append({})
    return [m if isinstance(m, dict) else {} for m in decoded]


def _decode_cdr_all(datas: list[bytes], n_fields: int) -> np.ndarray:
    """``(messages, 1 + n_fields)`` float64 from CDR payloads of float64 fields; a payload of
    another size or with another header gives a row of NaN."""
    from nhmr_exp.mcap_encode import CDR_HEADER

    size = 4 + 8 * (1 + n_fields)
    out = np.full((len(datas), 1 + n_fields), np.nan)
    for i, d in enumerate(datas):
        if len(d) == size and d[:4] == CDR_HEADER:
            out[i] = np.frombuffer(d, dtype="<f8", offset=4)
    return out


def _to_float_array(values: list[Any]) -> np.ndarray:
    """Convert decoded JSON values to float64, mapping null (and non-numbers) to NaN."""
    try:
        return np.array(values, dtype=np.float64)  # None -> nan
    except (TypeError, ValueError):
        return np.array(
            [
                float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else math.nan
                for v in values
            ],
            dtype=np.float64,
        )


def _read_fast(path: Path) -> RunLog | None:
    """read_run for a complete file whose JSON channels are all written like RunWriter's
    (``{"t":...,"<field>":...}`` in schema order): chunks decompressed and CRC-checked here,
    records and payloads parsed by compiled passes, numbers by orjson (~10x faster than the
    general path). None -- and the caller reads the general way -- for anything else."""
    try:
        import orjson  # noqa: F401
        import zstandard

        from nhmr_exp.mcap_encode import decode_channel, decode_channel_cdr, scan_records
    except ImportError:
        return None
    with open(path, "rb") as f:
        size, has_footer = _check_magic(f, path)
        if not has_footer:
            return None
        reader = SeekingReader(f, validate_crcs=True)
        summary = reader.get_summary()
        if summary is None or not summary.chunk_indexes:
            return None
        metadata = [(m.name, dict(m.metadata)) for m in reader.iter_metadata()]
        parts = []
        for ci in sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset):
            f.seek(ci.chunk_start_offset)
            head = f.read(9)
            if len(head) != 9 or head[0] != Opcode.CHUNK:
                return None
            body = f.read(int.from_bytes(head[1:9], "little"))
            # Chunk: start u64, end u64, uncompressed size u64, crc u32, compression str, records
            usize = int.from_bytes(body[16:24], "little")
            crc = int.from_bytes(body[24:28], "little")
            clen = int.from_bytes(body[28:32], "little")
            compression = body[32:32 + clen].decode("ascii", "replace")
            rlen = int.from_bytes(body[32 + clen:40 + clen], "little")
            data = body[40 + clen:40 + clen + rlen]
            if compression == "zstd":
                data = zstandard.ZstdDecompressor().decompress(data, max_output_size=usize)
            elif compression != "":
                return None
            if len(data) != usize or (crc and zlib.crc32(data) != crc):
                return None
            parts.append(data)
    buf = np.frombuffer(b"".join(parts), dtype=np.uint8)
    records = scan_records(buf)
    if records is None:
        return None
    cids, lts, starts, sizes = records
    channels: dict[str, dict[str, np.ndarray]] = {}
    for cid, channel in sorted(summary.channels.items()):
        if channel.message_encoding not in (MESSAGE_ENCODING, CDR_MESSAGE_ENCODING):
            continue
        schema = summary.schemas.get(channel.schema_id)
        fields = _schema_fields(schema)
        if fields is None or channel.topic in channels:
            return None
        sel = cids == cid
        if channel.message_encoding == CDR_MESSAGE_ENCODING:
            if schema.encoding != CDR_SCHEMA_ENCODING:
                return None
            arr = decode_channel_cdr(buf, starts[sel], sizes[sel], len(fields))
        elif schema.encoding != SCHEMA_ENCODING:
            return None
        else:
            arr = decode_channel(buf, starts[sel], sizes[sel], fields)
        if arr is None:
            return None
        log_times = lts[sel]
        t = arr[:, 0].copy()
        missing = np.isnan(t)
        if missing.any():
            t[missing] = log_times[missing] * 1e-9
        columns = {"t": t}
        for j, name in enumerate(fields):
            columns[name] = np.ascontiguousarray(arr[:, j + 1])
        if len(log_times) > 1 and np.any(np.diff(log_times) < 0):
            order = np.argsort(log_times, kind="stable")
            columns = {k: v[order] for k, v in columns.items()}
        channels[channel.topic] = columns
    known = set(summary.channels)
    if cids.size and not np.isin(cids, list(known)).all():
        return None
    return RunLog(path=path, metadata=_merged_metadata(metadata), channels=channels,
                  complete=True, note="")


def read_run(path: str | os.PathLike[str]) -> RunLog:
    """Read a run recorded by :class:`RunWriter` (JSON or CDR channels), or any MCAP with JSON
    channels.

    Complete files are read through their summary (files written by :class:`RunWriter`
    through a compiled fast path, with the same result). Files without a valid summary/footer
    (e.g. a run killed with SIGKILL) are read linearly: every message of the complete
    chunks and every metadata record written before the cut are returned, with
    ``complete=False`` and an explanatory ``note``.

    Parameters
    ----------
    path : str or os.PathLike
        The ``.mcap`` file.

    Returns
    -------
    RunLog
        Times ``t`` [s] and float64 fields (NaN where null) per topic, sorted by log time.

    Raises
    ------
    NotAnMcapFile
        If the file is empty or not MCAP.
    FileNotFoundError
        If the file does not exist.
    """
    path = Path(path)
    try:
        fast = _read_fast(path)
    except NotAnMcapFile:
        raise
    except Exception:  # anything unexpected: the general path decides
        fast = None
    if fast is not None:
        return fast
    scan = _scan(path, with_messages=True, keep_data=True)
    grouped: dict[str, tuple[str, list[str] | None, list[bytes], list[int]]] = {}
    for cid, channel in sorted(scan.channels.items()):
        enc = channel.message_encoding
        schema = scan.schemas.get(channel.schema_id)
        if enc == CDR_MESSAGE_ENCODING:
            # only RunWriter's ROS 2 definitions (float64 fields) are decoded here
            if schema is None or schema.encoding != CDR_SCHEMA_ENCODING or _schema_fields(schema) is None:
                continue
        elif enc != MESSAGE_ENCODING:
            continue
        _enc, fields, datas, lts = grouped.setdefault(channel.topic, (enc, _schema_fields(schema), [], []))
        if _enc != enc:
            continue
        datas.extend(scan.data.get(cid, ()))
        lts.extend(scan.log_times.get(cid, ()))

    channels: dict[str, dict[str, np.ndarray]] = {}
    for topic, (enc, fields, datas, lts) in grouped.items():
        log_times = np.array(lts, dtype=np.int64)
        if enc == CDR_MESSAGE_ENCODING:
            arr = _decode_cdr_all(datas, len(fields))
            t = arr[:, 0].copy()
            values = {name: np.ascontiguousarray(arr[:, j + 1]) for j, name in enumerate(fields)}
        else:
            messages = _decode_all(datas)
            if fields is None:  # no usable schema: fields in order of first appearance
                seen: dict[str, None] = {}
                for m in messages:
                    seen.update(dict.fromkeys(m))
                fields = [k for k in seen if k != "t"]
            t = _to_float_array([m.get("t") for m in messages])
            values = {name: _to_float_array([m.get(name) for m in messages]) for name in fields}
        missing = np.isnan(t)
        if missing.any():
            t[missing] = log_times[missing] * 1e-9
        columns = {"t": t}
        columns.update(values)
        if len(log_times) > 1 and np.any(np.diff(log_times) < 0):
            order = np.argsort(log_times, kind="stable")
            columns = {k: v[order] for k, v in columns.items()}
        channels[topic] = columns
    return RunLog(
        path=path,
        metadata=_merged_metadata(scan.metadata),
        channels=channels,
        complete=scan.complete,
        note=scan.note,
    )


def summarize(path: str | os.PathLike[str]) -> dict:
    """Summarize an MCAP run file without decoding its messages (for a CLI ``inspect``).

    Parameters
    ----------
    path : str or os.PathLike
        The ``.mcap`` file.

    Returns
    -------
    dict
        ``{"path": str, "complete": bool, "note": str, "profile": str, "library": str,
        "channels": {topic: {"schema": name, "messages": int, "fields": [str, ...]}},
        "start_s": float | None, "end_s": float | None,
        "metadata": {name: {key: value}}}``; ``start_s``/``end_s`` are the first/last
        message log times [s] (None without messages). For an incomplete file, counts and
        times cover the recovered messages only.

    Raises
    ------
    NotAnMcapFile
        If the file is empty or not MCAP.
    """
    path = Path(path)
    scan = _scan(path, with_messages=False, keep_data=False)
    channels: dict[str, dict[str, Any]] = {}
    for cid, channel in sorted(scan.channels.items()):
        schema = scan.schemas.get(channel.schema_id)
        entry = channels.setdefault(
            channel.topic,
            {
                "schema": schema.name if schema is not None else "",
                "messages": 0,
                "fields": _schema_fields(schema) or [],
            },
        )
        entry["messages"] += scan.counts.get(cid, 0)
    return {
        "path": str(path),
        "complete": scan.complete,
        "note": scan.note,
        "profile": scan.profile,
        "library": scan.library,
        "channels": channels,
        "start_s": None if scan.start_ns is None else scan.start_ns / 1e9,
        "end_s": None if scan.end_ns is None else scan.end_ns / 1e9,
        "metadata": _merged_metadata(scan.metadata),
    }
