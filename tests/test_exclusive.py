"""The cache's build lock (:func:`mrsolve.models.files.exclusive`): a
second holder waits for the first, also from another process, so that
workers filling the cache at once build an entry one after the other; or,
not waiting, is told at once that another holds it."""

from __future__ import annotations

import subprocess
import sys
import threading
import time

import pytest
from mrsolve.models.files import exclusive

pytest.importorskip("fcntl")  # POSIX only; elsewhere the lock is documented as absent

#: How long the first holder keeps the lock [s]: long enough to be seen.
HOLD = 0.3


def test_second_holder_waits_for_the_first(tmp_path):
    lock = tmp_path / "entry.lock"
    events = []
    held = threading.Event()

    def first():
        with exclusive(lock):
            held.set()
            time.sleep(HOLD)
            events.append("first done")

    t = threading.Thread(target=first)
    t.start()
    held.wait()
    with exclusive(lock):
        events.append("second in")
    t.join()
    assert events == ["first done", "second in"]


def test_without_waiting_a_held_lock_is_refused(tmp_path):
    lock = tmp_path / "entry.lock"
    with exclusive(lock) as first:
        with exclusive(lock, wait=False) as second:
            assert first and not second
    with exclusive(lock, wait=False) as again:
        assert again


def test_another_process_waits(tmp_path):
    lock = tmp_path / "entry.lock"
    holder = (
        "import sys, time\n"
        "from mrsolve.models.files import exclusive\n"
        "with exclusive(sys.argv[1]):\n"
        "    print('held', flush=True)\n"
        f"    time.sleep({HOLD})\n"
    )
    p = subprocess.Popen(
        [sys.executable, "-c", holder, str(lock)], stdout=subprocess.PIPE, text=True
    )
    assert p.stdout.readline().strip() == "held"
    started = time.perf_counter()
    with exclusive(lock):
        waited = time.perf_counter() - started
    p.wait()
    assert waited > HOLD / 3  # it waited for the other process to let go
