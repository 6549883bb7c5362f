"""A frame's warning line reaches the terminal even while another thread decodes a PNG (which
sends file descriptor 2 to /dev/null for libpng's own lines)."""

from __future__ import annotations

import subprocess
import sys

from tests.helpers import ROOT

# in a process of its own: its sys.stderr writes file descriptor 2 itself (pytest's capture
# would write around it)
SCRIPT = """
import threading, time
from depthloop.io.cityscapes import _quiet_stderr
from depthloop.command.frame_jobs import warn

decoding = threading.Event()

def decode():
    with _quiet_stderr():
        decoding.set()
        time.sleep(0.3)  # a long decode: fd 2 is /dev/null meanwhile

thread = threading.Thread(target=decode)
thread.start()
decoding.wait()
warn(["map.png: its right view does not match"])
thread.join()
"""


def test_a_warning_waits_for_a_decode_in_another_thread():
    result = subprocess.run(
        [sys.executable, "-c", SCRIPT], cwd=ROOT, capture_output=True, text=True, check=True
    )
    assert "depthloop: warning: map.png: its right view does not match" in result.stderr
