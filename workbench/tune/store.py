"""Durable SQLite result store: one row per finished task.

Layout of ``DIR/results.sqlite``::

    meta(key TEXT PRIMARY KEY, value TEXT)          -- job identity (JSON values)
    results(task_id TEXT PRIMARY KEY, payload TEXT, -- JSON result of one task
            elapsed_s REAL, finished_at REAL)

Each :meth:`ResultStore.put` is its own transaction, so a crash (even
SIGKILL) leaves every finished task either fully recorded or absent. The
``meta`` table records the job identity (design hash, seed, sizes, ...);
opening a store with a different identity raises :class:`StoreMismatch`
instead of mixing results. Resume = skip the task ids already present.
"""

from __future__ import annotations

import json
import sqlite3
import time
from pathlib import Path
from typing import Iterable, Mapping

from workbench.errors import StoreMismatch, WorkbenchError

__all__ = ["ResultStore", "StoreMismatch", "DB_NAME"]

DB_NAME = "results.sqlite"



class ResultStore:
    """A durable task-result store in directory ``dir``.

    Parameters
    ----------
    dir : str or Path
        Created if missing.
    meta : Mapping
        JSON-safe job identity. On a new store it is recorded; on an
        existing one it must be equal, key by key.

    Raises
    ------
    StoreMismatch
        When the existing store was written for a different job.
    """

    def __init__(self, dir, meta: Mapping):
        self.dir = Path(dir)
        self.dir.mkdir(parents=True, exist_ok=True)
        self.path = self.dir / DB_NAME
        self._conn = sqlite3.connect(str(self.path), timeout=30.0, isolation_level=None)
        self._conn.execute("PRAGMA journal_mode=WAL")
        # WAL + NORMAL: each commit is atomic and survives a process crash (SIGKILL);
        # only an OS crash / power loss could drop the last few commits.
        self._conn.execute("PRAGMA synchronous=NORMAL")
        mismatch = None
        with self._tx():
            self._conn.execute("CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL)")
            self._conn.execute("CREATE TABLE IF NOT EXISTS results (task_id TEXT PRIMARY KEY, "
                               "payload TEXT NOT NULL, elapsed_s REAL, finished_at REAL)")
            old = dict(self._conn.execute("SELECT key, value FROM meta").fetchall())
            new = {str(k): json.dumps(v, sort_keys=True) for k, v in meta.items()}
            if not old:
                self._conn.executemany("INSERT INTO meta VALUES (?, ?)", sorted(new.items()))
            elif old != new:
                diff = sorted(k for k in set(old) | set(new) if old.get(k) != new.get(k))
                mismatch = "; ".join(f"{k}: stored {old.get(k, '<absent>')}, now {new.get(k, '<absent>')}"
                                     for k in diff[:4])
        if mismatch is not None:
            self._conn.close()
            raise StoreMismatch(
                f"the result store {self.path} belongs to a different job ({mismatch}); "
                f"use a new --out directory or delete the store to start over")
        self.meta = {k: json.loads(v) for k, v in (old or new).items()}

    class _Tx:
        def __init__(self, conn):
            self.conn = conn

        def __enter__(self):
            self.conn.execute("BEGIN IMMEDIATE")
            return self.conn

        def __exit__(self, et, ev, tb):
            self.conn.execute("COMMIT" if et is None else "ROLLBACK")
            return False

    def _tx(self):
        return ResultStore._Tx(self._conn)

    # -- writing ------------------------------------------------------------
    def put(self, task_id: str, payload, elapsed_s: float | None = None) -> bool:
        """Record one finished task atomically; returns False if it was already there."""
        text = json.dumps(payload, sort_keys=True, allow_nan=True)
        with self._tx() as c:
            cur = c.execute("INSERT OR IGNORE INTO results VALUES (?, ?, ?, ?)",
                            (str(task_id), text, elapsed_s, time.time()))
            return cur.rowcount == 1

    def put_many(self, items, elapsed_s: float | None = None) -> int:
        """Record several finished tasks in ONE transaction (all or none);
        returns how many were new (existing ids are left untouched)."""
        now = time.time()
        rows = [(str(k), json.dumps(v, sort_keys=True, allow_nan=True), elapsed_s, now) for k, v in items]
        with self._tx() as c:
            n = 0
            for r in rows:
                n += c.execute("INSERT OR IGNORE INTO results VALUES (?, ?, ?, ?)", r).rowcount
            return n

    # -- reading ------------------------------------------------------------
    def done_ids(self) -> set:
        return {r[0] for r in self._conn.execute("SELECT task_id FROM results")}

    def get(self, task_id: str):
        row = self._conn.execute("SELECT payload FROM results WHERE task_id = ?", (str(task_id),)).fetchone()
        return None if row is None else json.loads(row[0])

    def get_many(self, task_ids: Iterable[str]) -> dict:
        ids = list(task_ids)
        out = {}
        for i in range(0, len(ids), 500):
            chunk = ids[i:i + 500]
            q = "SELECT task_id, payload FROM results WHERE task_id IN (%s)" % ",".join("?" * len(chunk))
            out.update({k: json.loads(v) for k, v in self._conn.execute(q, chunk)})
        return out

    def all(self) -> dict:
        return {k: json.loads(v) for k, v in self._conn.execute("SELECT task_id, payload FROM results")}

    def __contains__(self, task_id) -> bool:
        return self._conn.execute("SELECT 1 FROM results WHERE task_id = ?", (str(task_id),)).fetchone() is not None

    def __len__(self) -> int:
        return int(self._conn.execute("SELECT COUNT(*) FROM results").fetchone()[0])

    def close(self) -> None:
        try:
            self._conn.close()
        except sqlite3.Error:
            pass

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False
