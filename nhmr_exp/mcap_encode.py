"""Fast encoding of a block of samples into MCAP Message records with JSON payloads (or CDR
ones, ``log.encoding=cdr``: :func:`encode_block_cdr`), and the matching fast decoding (used by
:class:`nhmr_exp.recording.RunWriter` and :func:`nhmr_exp.recording.read_run`; the compiled
passes are built on first use).

A run at 1 kHz logs 43 float64 values per step (7 channels); written one JSON message per
sample and channel, as Foxglove wants them, that is ~860 000 numbers and 140 000 records
for the default 20 s run. Two steps, each done for the whole block at once:

1. **Numbers to text** -- ``orjson.dumps`` of each channel's ``(samples, 1 + fields)``
   float64 array: shortest text that round-trips exactly (Ryu), non-finite values as
   ``null``, at ~35 ns a number (Python's ``repr`` costs ~450 ns). The text is one JSON
   array of rows, ``[[t,x,y,...],[t,x,y,...],...]``.
2. **Records** -- a compiled pass (:func:`_assemble`) walks those rows once and writes, sample
   by sample and channel by channel, the complete Message record (opcode, length, channel id,
   sequence, log time, publish time) whose payload is the row with its keys put back,
   ``{"t":...,"x":...,...}``, and the offset of each record for the chunk's message index.

The JSON of a row never contains ``[``, ``]`` or ``,`` inside a number, so the walk needs no
JSON parser; it checks every row's value count and fails loudly if the text is not what it
expects.
"""

from __future__ import annotations

import json

import numpy as np

__all__ = ["CDR_HEADER", "Layout", "decode_channel_cdr", "encode_block", "encode_block_cdr", "key_fragments"]

_ASSEMBLE = None


def key_fragments(fields: list[str]) -> list[bytes]:
    """The constant parts of a message ``{"t":<t>,"<f1>":<v1>,...}``: ``b'{"t":'``, then
    ``b',"<f>":'`` per field, then ``b'}'`` (keys escaped by :func:`json.dumps`)."""
    parts = [b'{"t":']
    for name in fields:
        parts.append(b"," + json.dumps(name).encode("ascii") + b":")
    parts.append(b"}")
    return parts


def _put_header_py(out, o, rec_len, cid, seq, lt):
    """The 31-byte header of a Message record at ``out[o:]``: opcode 0x05, u64 record length,
    u16 channel id, u32 sequence, u64 log time, u64 publish time (= log time), little-endian."""
    out[o] = 5
    for b in range(8):
        out[o + 1 + b] = (rec_len >> (8 * b)) & 0xFF
    out[o + 9] = cid & 0xFF
    out[o + 10] = (cid >> 8) & 0xFF
    for b in range(4):
        out[o + 11 + b] = (seq >> (8 * b)) & 0xFF
    for b in range(8):
        byte = (lt >> (8 * b)) & 0xFF
        out[o + 15 + b] = byte
        out[o + 23 + b] = byte


#: the passes below call this name; :func:`_jit` replaces it by its compiled version first
_put_header = _put_header_py


def _jit(func):
    """``func`` compiled by numba (cached), after the record-header helper it calls."""
    global _put_header
    from numba import njit

    if _put_header is _put_header_py:
        _put_header = njit(cache=True)(_put_header_py)
    return njit(cache=True)(func)


def _assemble_py(src, src_start, n_vals, frags, frag_pos, frag_first, channel_ids,
                 sequences, log_times, base_offset):
    """The compiled pass (see the module docstring). Returns ``(records, offsets, error)``.

    ``src[src_start[c]:src_start[c+1]]`` is channel ``c``'s orjson text with ``n_rows``
    rows of ``n_vals[c]`` values; fragment ``j`` of channel ``c`` is
    ``frags[frag_pos[frag_first[c] + j]:frag_pos[frag_first[c] + j + 1]]``. ``offsets[c, i]``
    is the position of the record of (channel ``c``, sample ``i``) plus ``base_offset``.
    ``error`` is 0, or 1 when the text does not have the expected shape.

    One walk over the text: each channel keeps a cursor at its next row, and the bytes of a
    value are copied as they are scanned. The output size is known beforehand: a row
    ``[v0,...,vn]`` (``n + 2`` bytes of brackets and commas) becomes a 31-byte header and
    the values with their key fragments; the outer brackets and the row separators go.
    """
    n_ch = src_start.shape[0] - 1
    n_rows = sequences.shape[0]
    offsets = np.empty((n_ch, n_rows), dtype=np.int64)
    bad = (np.empty(0, np.uint8), offsets, 1)
    total = 0
    for c in range(n_ch):
        nv = n_vals[c]
        keys_len = frag_pos[frag_first[c] + nv + 1] - frag_pos[frag_first[c]]
        total += (src_start[c + 1] - src_start[c]) - 2 - (n_rows - 1) + n_rows * (31 + keys_len - nv - 1)
    if total < 0:
        return bad
    out = np.empty(total, dtype=np.uint8)
    cur = np.empty(n_ch, dtype=np.int64)
    for c in range(n_ch):
        if src_start[c + 1] - src_start[c] < 2 or src[src_start[c]] != 91:  # the outer '['
            return bad
        cur[c] = src_start[c] + 1
    o = 0
    for i in range(n_rows):
        seq = np.int64(sequences[i])
        lt = np.int64(log_times[i])
        for c in range(n_ch):
            nv = n_vals[c]
            f = frag_first[c]
            p = cur[c]
            end = src_start[c + 1]
            if p >= end or src[p] != 91:  # '[' opens a row
                return bad
            p += 1
            start = o
            o += 31
            # payload: fragment 0, value 0, fragment 1 (starts with ','), value 1, ..., '}'
            for j in range(nv + 1):
                a = frag_pos[f + j]
                b = frag_pos[f + j + 1]
                if o + (b - a) > total:
                    return bad
                for q in range(a, b):
                    out[o] = frags[q]
                    o += 1
                if j == nv:
                    break
                while True:  # value j: the bytes up to the next ',' (or the ']' after the last)
                    if p >= end:
                        return bad
                    ch = src[p]
                    p += 1
                    if ch == 44 or ch == 93:
                        break
                    if o >= total:
                        return bad
                    out[o] = ch
                    o += 1
                if (ch == 93) != (j == nv - 1):  # too few or too many values in the row
                    return bad
            # then the ',' before the next row, or the outer ']' after the last one
            if p >= end or src[p] != (93 if i == n_rows - 1 else 44):
                return bad
            cur[c] = p + 1
            offsets[c, i] = base_offset + start
            _put_header(out, start, np.int64(o - start - 9), np.int64(channel_ids[c]), seq, lt)
    for c in range(n_ch):
        if cur[c] != src_start[c + 1]:
            return bad
    if o != total:
        return bad
    return out, offsets, 0


def _assemble():
    global _ASSEMBLE
    if _ASSEMBLE is None:
        _ASSEMBLE = _jit(_assemble_py)
    return _ASSEMBLE


class Layout:
    """The constant part of a writer's messages: channel ids and key fragments."""

    def __init__(self, channels: list[tuple[int, list[str]]]) -> None:
        self.channel_ids = np.array([cid for cid, _ in channels], dtype=np.int64)
        self.n_vals = np.array([1 + len(fields) for _, fields in channels], dtype=np.int64)
        frags: list[bytes] = []
        first = []
        for _, fields in channels:
            first.append(len(frags))
            frags.extend(key_fragments(fields))
        pos = np.zeros(len(frags) + 1, dtype=np.int64)
        pos[1:] = np.cumsum([len(f) for f in frags])
        self.frags = np.frombuffer(b"".join(frags), dtype=np.uint8).copy()
        self.frag_pos = pos
        self.frag_first = np.array(first, dtype=np.int64)


def encode_block(layout: Layout, columns: list[np.ndarray], sequences: np.ndarray,
                 log_times: np.ndarray, base_offset: int) -> tuple[np.ndarray, np.ndarray]:
    """Message records for one block.

    Parameters
    ----------
    layout : Layout
        Channel ids and keys, in the order of ``columns``.
    columns : list of numpy.ndarray
        Per channel, the C-contiguous float64 array ``(samples, 1 + fields)``: time, then the
        fields in schema order.
    sequences, log_times : numpy.ndarray
        Per sample: the record's sequence number (< 2**32) and log/publish time [ns].
    base_offset : int
        Position of the first record in the chunk (for the message index).

    Returns
    -------
    records : numpy.ndarray of uint8
        The records, interleaved sample by sample in channel order.
    offsets : numpy.ndarray of int64, shape (channels, samples)
        Each record's position in the chunk.
    """
    import orjson

    if sequences.shape[0] == 0:
        return np.empty(0, np.uint8), np.empty((len(columns), 0), np.int64)
    texts = [orjson.dumps(col, option=orjson.OPT_SERIALIZE_NUMPY) for col in columns]
    start = np.zeros(len(texts) + 1, dtype=np.int64)
    start[1:] = np.cumsum([len(t) for t in texts])
    src = np.frombuffer(b"".join(texts), dtype=np.uint8)
    out, offsets, err = _assemble()(src, start, layout.n_vals, layout.frags, layout.frag_pos,
                                    layout.frag_first, layout.channel_ids,
                                    np.ascontiguousarray(sequences, dtype=np.int64),
                                    np.ascontiguousarray(log_times, dtype=np.int64),
                                    np.int64(base_offset))
    if err:
        raise RuntimeError("mcap_encode: orjson text of a block is not an array of rows "
                           "of the expected length")
    return out, offsets


# ---------------------------------------------------------------------- CDR (log.encoding=cdr)
#: The 4-byte XCDR1 encapsulation header of a little-endian plain CDR payload (CDR_LE, no options)
CDR_HEADER = b"\x00\x01\x00\x00"

_ASSEMBLE_CDR = None


def _assemble_cdr_py(vals, val_start, n_vals, channel_ids, sequences, log_times, base_offset):
    """Message records with CDR payloads: for (sample ``i``, channel ``c``) the 31-byte record
    header, the 4-byte encapsulation header and the row's ``n_vals[c]`` float64 values in
    little-endian byte order (a ROS 2 message of ``float64`` fields: each at an offset that is
    a multiple of 8 after the encapsulation header, so no padding). ``vals`` holds the
    channels' ``(samples, n_vals[c])`` arrays as bytes, channel ``c`` from ``val_start[c]``.
    Returns ``(records, offsets)``."""
    n_ch = n_vals.shape[0]
    n_rows = sequences.shape[0]
    offsets = np.empty((n_ch, n_rows), dtype=np.int64)
    per_row = 0
    for c in range(n_ch):
        per_row += 35 + 8 * n_vals[c]
    out = np.empty(per_row * n_rows, dtype=np.uint8)
    o = 0
    for i in range(n_rows):
        seq = np.int64(sequences[i])
        lt = np.int64(log_times[i])
        for c in range(n_ch):
            nb = 8 * n_vals[c]
            rec_len = 22 + 4 + nb
            offsets[c, i] = base_offset + o
            _put_header(out, o, np.int64(rec_len), np.int64(channel_ids[c]), seq, lt)
            out[o + 31] = 0
            out[o + 32] = 1
            out[o + 33] = 0
            out[o + 34] = 0
            o += 35
            a = val_start[c] + i * nb
            out[o:o + nb] = vals[a:a + nb]
            o += nb
    return out, offsets


def encode_block_cdr(layout: Layout, columns: list[np.ndarray], sequences: np.ndarray,
                     log_times: np.ndarray, base_offset: int) -> tuple[np.ndarray, np.ndarray]:
    """:func:`encode_block` with CDR payloads instead of JSON (same arguments and results):
    each message is :data:`CDR_HEADER` followed by the row's float64 values, little-endian,
    bit for bit (NaN and infinities included)."""
    global _ASSEMBLE_CDR
    if sequences.shape[0] == 0:
        return np.empty(0, np.uint8), np.empty((len(columns), 0), np.int64)
    if _ASSEMBLE_CDR is None:
        _ASSEMBLE_CDR = _jit(_assemble_cdr_py)
    blocks = [np.ascontiguousarray(col, dtype="<f8").view(np.uint8).reshape(-1) for col in columns]
    start = np.zeros(len(blocks), dtype=np.int64)
    start[1:] = np.cumsum([b.shape[0] for b in blocks])[:-1]
    return _ASSEMBLE_CDR(np.concatenate(blocks), start, layout.n_vals, layout.channel_ids,
                         np.ascontiguousarray(sequences, dtype=np.int64),
                         np.ascontiguousarray(log_times, dtype=np.int64), np.int64(base_offset))


def decode_channel_cdr(buf: np.ndarray, starts: np.ndarray, sizes: np.ndarray,
                       n_fields: int) -> np.ndarray | None:
    """``(messages, 1 + n_fields)`` float64 from CDR payloads of ``float64`` fields written by
    :func:`encode_block_cdr` (little-endian, the time first), or None if a payload is not
    exactly that (another size, a big-endian or XCDR2 header)."""
    nb = 8 * (1 + n_fields)
    m = starts.shape[0]
    if m == 0:
        return np.empty((0, 1 + n_fields))
    if np.any(sizes != 4 + nb) or starts.min() < 0 or starts.max() + 4 + nb > buf.shape[0]:
        return None
    head = buf[starts[:, None] + np.arange(4)]
    if np.any(head != np.frombuffer(CDR_HEADER, np.uint8)):
        return None
    raw = buf[(starts + 4)[:, None] + np.arange(nb)]
    return np.ascontiguousarray(raw).view("<f8").astype(np.float64, copy=False).reshape(m, 1 + n_fields)


# ------------------------------------------------------------------------------ reading back
_RECORDS = None
_STRIP = None


def _records_py(buf):
    """Message records of decompressed chunk data: (channel ids, log times, payload starts,
    payload lengths), or a negative count if the data are not a sequence of records."""
    n = buf.shape[0]
    count = 0
    p = 0
    while p + 9 <= n:  # first pass: count the messages
        length = 0
        for b in range(8):
            length |= np.int64(buf[p + 1 + b]) << (8 * b)
        if length < 0 or p + 9 + length > n:
            return (np.empty(0, np.int64), np.empty(0, np.int64), np.empty(0, np.int64),
                    np.empty(0, np.int64), -1)
        if buf[p] == 5:
            count += 1
        p += 9 + length
    if p != n:
        return (np.empty(0, np.int64), np.empty(0, np.int64), np.empty(0, np.int64),
                np.empty(0, np.int64), -1)
    cid = np.empty(count, np.int64)
    lt = np.empty(count, np.int64)
    start = np.empty(count, np.int64)
    size = np.empty(count, np.int64)
    k = 0
    p = 0
    while p < n:
        length = 0
        for b in range(8):
            length |= np.int64(buf[p + 1 + b]) << (8 * b)
        if buf[p] == 5:
            if length < 22:
                return cid, lt, start, size, -1
            cid[k] = np.int64(buf[p + 9]) | (np.int64(buf[p + 10]) << 8)
            v = np.int64(0)
            for b in range(8):
                v |= np.int64(buf[p + 15 + b]) << (8 * b)
            lt[k] = v
            start[k] = p + 31
            size[k] = length - 22
            k += 1
        p += 9 + length
    return cid, lt, start, size, count


def _strip_py(buf, starts, sizes, frags, frag_pos, n_vals):
    """``[[v,v,...],...]`` from payloads ``{"t":v,"x":v,...}`` whose keys are exactly the
    fragments; returns (text, ok)."""
    total = 2
    for i in range(starts.shape[0]):
        total += sizes[i] + 3
    out = np.empty(total, np.uint8)
    o = 0
    out[o] = 91
    o += 1
    for i in range(starts.shape[0]):
        if i:
            out[o] = 44
            o += 1
        out[o] = 91
        o += 1
        p = starts[i]
        end = p + sizes[i]
        for j in range(n_vals + 1):
            a = frag_pos[j]
            length = frag_pos[j + 1] - a
            if p + length > end:
                return out[:0], False
            for q in range(length):  # the key fragment must be there, byte for byte
                if buf[p + q] != frags[a + q]:
                    return out[:0], False
            p += length
            if j == n_vals:
                break
            if j:
                out[o] = 44
                o += 1
            v0 = p
            while p < end and buf[p] != 44 and buf[p] != 125:  # a number or null
                out[o] = buf[p]
                o += 1
                p += 1
            if p == v0:
                return out[:0], False
        if p != end:
            return out[:0], False
        out[o] = 93
        o += 1
    out[o] = 93
    o += 1
    return out[:o], True


def decode_channel(buf: np.ndarray, starts: np.ndarray, sizes: np.ndarray,
                   fields: list[str]) -> np.ndarray | None:
    """``(messages, 1 + fields)`` float64 (NaN for null) from the payloads of one channel
    written by :func:`encode_block`, or None if a payload is not exactly of that form."""
    global _STRIP
    import orjson

    if _STRIP is None:
        from numba import njit

        _STRIP = njit(cache=True)(_strip_py)
    frags = key_fragments(fields)
    pos = np.zeros(len(frags) + 1, dtype=np.int64)
    pos[1:] = np.cumsum([len(f) for f in frags])
    text, ok = _STRIP(buf, starts, sizes, np.frombuffer(b"".join(frags), np.uint8), pos,
                      len(fields) + 1)
    if not ok:
        return None
    try:
        rows = orjson.loads(text.tobytes())
        arr = np.array(rows, dtype=np.float64) if rows else np.empty((0, len(fields) + 1))
    except (ValueError, TypeError):
        return None
    if arr.ndim != 2 or arr.shape[1] != len(fields) + 1:
        return None
    return arr


def scan_records(buf: np.ndarray):
    """(channel ids, log times, payload starts, payload sizes) of the Message records in
    decompressed chunk data, or None if the data are not a sequence of records."""
    global _RECORDS
    if _RECORDS is None:
        from numba import njit

        _RECORDS = njit(cache=True)(_records_py)
    cid, lt, start, size, count = _RECORDS(buf)
    return None if count < 0 else (cid, lt, start, size)
