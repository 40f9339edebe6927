"""Pickle-free messages over a multiprocessing Connection: a JSON header, then raw arrays.

Only plain JSON and raw numpy bytes cross the process boundary; images travel through shared
memory (see worker.py), so nothing large is copied through the pipe.
"""

from __future__ import annotations

import json
from multiprocessing.connection import Connection

import numpy as np


def send_message(conn: Connection, header: dict, arrays: dict[str, np.ndarray] | None = None
                 ) -> None:
    arrays = arrays or {}
    meta = {name: [str(a.dtype), list(a.shape)] for name, a in arrays.items()}
    conn.send_bytes(json.dumps({"header": header, "arrays": meta}).encode())
    for a in arrays.values():
        conn.send_bytes(np.ascontiguousarray(a).tobytes())


def recv_message(conn: Connection) -> tuple[dict, dict[str, np.ndarray]]:
    envelope = json.loads(conn.recv_bytes().decode())
    arrays = {}
    for name, (dtype, shape) in envelope["arrays"].items():
        arrays[name] = np.frombuffer(conn.recv_bytes(), dtype=np.dtype(dtype)).reshape(shape)
    return envelope["header"], arrays
