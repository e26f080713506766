"""runtime.malloc: large buffers freed by a thread go back to the system (RELIABILITY #8, issue 21).

Each case runs in a fresh interpreter: one 4 MB buffer freed (glibc then raises its dynamic mmap
threshold above the clouds' size), then a thread allocates 100 x 3 MB "clouds", each followed by
a small long-lived allocation, and they are freed. By default glibc keeps the clouds' pages in
that thread's arena (resident memory stays up by ~290 MB); with `bound_large_allocations()` they
are unmapped one by one.
"""

from __future__ import annotations

import os
import platform
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
SCRIPT = """
import ctypes, sys, threading
from runtime.malloc import bound_large_allocations
if sys.argv[1] == "bound":
    assert bound_large_allocations()
def rss_mb():
    with open("/proc/self/status") as f:
        return next(int(ln.split()[1]) // 1024 for ln in f if ln.startswith("VmRSS:"))
b = bytearray(4_000_000)
del b
clouds, pins = [], []
def work():
    for _ in range(100):
        clouds.append(bytearray(3_000_000))
        pins.append(ctypes.create_string_buffer(4000))
t = threading.Thread(target=work)
t.start()
t.join()
held = rss_mb()
clouds.clear()
print(held, rss_mb())
"""

pytestmark = pytest.mark.skipif(
    platform.system() != "Linux" or platform.libc_ver()[0] != "glibc", reason="glibc's mallopt"
)


def _held_and_after(mode: str) -> tuple[int, int]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("MALLOC_")}
    env["PYTHONPATH"] = str(REPO)
    out = subprocess.run(
        [sys.executable, "-c", SCRIPT, mode], env=env, capture_output=True, text=True, timeout=60, check=True
    ).stdout
    held, after = (int(v) for v in out.split())
    return held, after


def test_freed_clouds_leave_resident_memory_with_the_bound() -> None:
    held, after = _held_and_after("bound")
    assert held - after > 250, (held, after)  # ~290 MB given back


def test_control_without_the_bound_glibc_keeps_them() -> None:
    """The cause, shown: the same allocations without the bound stay resident."""
    held, after = _held_and_after("default")
    assert held - after < 50, (held, after)
