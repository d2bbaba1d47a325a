"""Ctrl+C ends `dsops view` within a few seconds even when FiftyOne's services are slow to stop."""
import signal
import subprocess
import sys
import textwrap
import time

import pytest

SCRIPT = textwrap.dedent("""
    import sys, threading, time
    from dsops.commands import view
    from dsops.curate import fiftyone_db

    fiftyone_db.disconnect = lambda: None

    class Session:
        def close(self):
            time.sleep(float(sys.argv[1]))   # FiftyOne waiting for a service process that takes its time

    if len(sys.argv) > 2:   # a thread the interpreter's exit waits for (FiftyOne leaves such threads behind)
        threading.Thread(target=time.sleep, args=(float(sys.argv[2]),), name="left-behind").start()
    view.shutdown(Session(), seconds=1.0)
    print("returned", flush=True)
""")


def _run(close_s: float, *left_behind_s: float):
    t = time.monotonic()
    p = subprocess.run([sys.executable, "-c", SCRIPT, str(close_s), *map(str, left_behind_s)], capture_output=True,
                       text=True, timeout=120)
    return p, time.monotonic() - t


def test_a_slow_shutdown_is_cut_at_its_limit_and_still_exits_0():
    p, seconds = _run(60)
    assert p.returncode == 0, p.stderr
    assert "still stopping after 1 s" in p.stderr and "returned" not in p.stdout
    assert seconds < 20  # interpreter start + imports + the 1 s limit, far below the 60 s close


def test_a_quick_shutdown_returns_normally():
    p, _ = _run(0)
    assert p.returncode == 0 and "returned" in p.stdout and "still stopping" not in p.stderr


def test_an_exit_held_up_after_a_quick_shutdown_is_cut_too():
    p, seconds = _run(0, 60)
    assert p.returncode == 0 and "returned" in p.stdout, p.stderr
    assert seconds < 20  # not the 60 s the left-behind thread would hold the interpreter's exit


STOPS = textwrap.dedent("""
    import time
    from dsops.commands import view

    view._stop_on_signals()
    try:
        print("waiting", flush=True)
        time.sleep(60)
    except KeyboardInterrupt:
        print("interrupted", flush=True)
""")


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_ctrl_c_and_sigterm_stop_it_even_when_started_with_sigint_ignored(sig):
    # a background job (`cmd &`, nohup, a CI runner) starts with SIGINT ignored, and Python then raises no
    # KeyboardInterrupt for it: `dsops view` stopped by Ctrl+C / SIGINT would wait forever
    p = subprocess.Popen([sys.executable, "-c", STOPS], stdout=subprocess.PIPE, text=True,
                         preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_IGN))
    assert p.stdout.readline().strip() == "waiting"
    p.send_signal(sig)
    out, _ = p.communicate(timeout=20)
    assert "interrupted" in out and p.returncode == 0
