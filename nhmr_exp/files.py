"""Files every edge writes: one atomic text writer, one list of run statuses.

Below both of its users (:mod:`nhmr_exp.experiment`, :mod:`nhmr_exp.report`), imports nothing of
the project.
"""

from __future__ import annotations

import os
import secrets
from pathlib import Path

#: status of a simulation or a job, in report order. ``completed``: ran to the horizon;
#: ``diverged``: the loop stopped at a divergence limit (a result, not an error);
#: ``interrupted``: stopped by a signal; ``failed``: a config error or an exception.
#: A job's ``metrics.json`` also says ``running`` while the job runs (not a final status).
STATUSES = ("completed", "diverged", "interrupted", "failed")


def atomic_write_text(path: str | os.PathLike, text: str) -> None:
    """Write ``text`` (UTF-8) to ``path`` atomically: a temporary file in the same folder,
    ``fsync``, then ``os.replace``. Readers see the old content or the new, never a part.

    The temporary file is created with mode ``0o666`` through ``os.open``, so the kernel applies
    the process umask (and a default ACL) exactly as for a plain ``open(path, "w")``: with
    umask 022 the file is 0644, not the 0600 of :func:`tempfile.mkstemp`. The umask is never
    changed (``os.umask`` would race with other threads creating files).

    Parameters
    ----------
    path : path-like
        Final file; its folder is created if missing.
    text : str
        The whole content.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_CLOEXEC", 0)
    for _ in range(100):
        tmp = path.parent / f".{path.name}.{secrets.token_hex(6)}.tmp"
        try:
            fd = os.open(tmp, flags, 0o666)
            break
        except FileExistsError:  # pragma: no cover - 48 random bits
            continue
    else:  # pragma: no cover
        raise FileExistsError(f"{path}: could not create a temporary file beside it")
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise
