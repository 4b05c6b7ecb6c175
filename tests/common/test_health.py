"""Resource figures of the health message and the benchmarks."""

import subprocess
import sys

import numpy as np
import pytest

from common.runtime.health import peak_rss_bytes


def test_a_childs_peak_rss_is_its_own_not_the_parents_it_was_forked_from():
    ballast = np.ones(300 * 2**20, np.uint8)  # 300 MiB resident in this process
    script = "import sys; print('up', flush=True); sys.stdin.read()"
    child = subprocess.Popen([sys.executable, "-c", script], stdin=subprocess.PIPE, stdout=subprocess.PIPE)
    try:
        assert child.stdout.readline() == b"up\n"
        assert peak_rss_bytes() >= ballast.nbytes
        assert 1e6 < peak_rss_bytes(child.pid) < 100e6  # a bare interpreter, whatever its parent held
    finally:
        child.communicate(b"")
    with pytest.raises(ProcessLookupError, match=str(child.pid)):
        peak_rss_bytes(child.pid)
