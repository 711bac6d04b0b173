"""One writer per campaign: an advisory lock file next to the result database.

Two ``hrieval bench`` of one campaign on one database would both run every missing run (SQLite keeps
them safe, but the work is done twice and the second one's records are dropped as duplicates). The
campaign's runner holds :func:`campaign_lock` for as long as it runs; a second one is refused with a
:class:`StoreError` naming the session that holds it. The lock is ``flock`` on
``<db>.campaign-<id>.lock``: the kernel releases it when its process ends, however it ends (SIGKILL
included), so a session found ``running`` by the holder of the lock is a stale one (its process died) —
the runner marks those ``interrupted``. The file is removed when the lock is released.

Locks are advisory and local: processes on other machines sharing the folder over NFS may not see them.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
from collections.abc import Callable, Iterator
from pathlib import Path

from hrieval.errors import StoreError


def lock_path(db_path: str | Path, campaign_id: int) -> Path:
    """The lock file of campaign ``campaign_id`` of the database at ``db_path``."""
    db_path = Path(db_path)
    return db_path.with_name(f"{db_path.name}.campaign-{int(campaign_id)}.lock")


@contextlib.contextmanager
def campaign_lock(
    db_path: str | Path, campaign_id: int, *, holder: Callable[[], str] = lambda: "another process"
) -> Iterator[None]:
    """Hold the campaign's lock; :class:`StoreError` at once if another process holds it.

    ``holder``: called when the lock is taken, to say who holds it in the message.
    """
    path = lock_path(db_path, campaign_id)
    while True:
        try:
            fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
        except OSError as exc:
            raise StoreError(f"cannot create the campaign lock file {path}: {exc.strerror}") from exc
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            raise StoreError(
                f"campaign {campaign_id} of {db_path} is being run by {holder()}; a second hrieval bench on it would "
                "repeat its runs — wait for it to finish (or stop it; the next run resumes), or use another --db"
            ) from None
        try:
            same = os.fstat(fd).st_ino == os.stat(path).st_ino
        except FileNotFoundError:
            same = False
        if same:
            break
        os.close(fd)  # the holder removed the file between our open and our lock: lock the new one
    try:
        yield
    finally:
        with contextlib.suppress(OSError):
            os.unlink(path)
        os.close(fd)
