# The long calls release the GIL. Deterministic check with a FIFO: a thread reads a record from a named
# pipe that the main thread writes. If read_record kept the GIL while blocked on the pipe, the main thread
# could not run to write it: deadlock, caught by the subprocess timeout. (The other long calls release the
# GIL the same way, py::gil_scoped_release around the library call; they cannot block on input.)
import os
import subprocess
import sys
import textwrap

import pytest

CHILD = textwrap.dedent("""
    import os, sys, threading
    import vgyro
    path = sys.argv[1]
    os.mkfifo(path)
    res = {}
    def reader():
        try:
            res["rec"] = vgyro.read_record(path)
        except Exception as e:  # reported below
            res["err"] = e
    t = threading.Thread(target=reader)
    t.start()
    with open(path, "w") as f:
        f.write("t_s,g0,g1\\n")
        for k in range(2000):
            f.write(f"{k * 0.01},{k * 1e-3},{-k * 1e-3}\\n")
    t.join()
    if "err" in res:
        raise res["err"]
    assert res["rec"].rates_rad_s.shape == (2000, 2), res["rec"].rates_rad_s.shape
    print("ok")
""")


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="needs named pipes")
def test_read_record_releases_the_gil(tmp_path):
    r = subprocess.run([sys.executable, "-c", CHILD, str(tmp_path / "rec.csv")], capture_output=True, text=True,
                       timeout=120, env=os.environ.copy())
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "ok"
