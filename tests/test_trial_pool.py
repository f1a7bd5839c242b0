"""eval-plan's trial workers: they exit with their parent, and stopping a pool ends them at once."""

from __future__ import annotations

from pathlib import Path


def test_a_trial_worker_exits_with_its_parent(tmp_path):
    """A plan-trial worker whose parent is killed (kill -9: no Ctrl-C reaches it) stops within a second or two
    instead of finishing a trial nobody will read."""
    import os
    import signal
    import subprocess
    import sys
    import time

    script = tmp_path / "parent.py"
    script.write_text(
        "import multiprocessing as mp, os, sys, time\n"
        "from vtdata.eval.trials import _worker_init\n"
        "def child(parent, ready):\n"
        "    _worker_init(parent)\n"
        "    open(ready, 'w').close()\n"
        "    time.sleep(120)\n"
        "if __name__ == '__main__':\n"
        "    p = mp.get_context('spawn').Process(target=child, args=(os.getpid(), sys.argv[1]))\n"
        "    p.start()\n"
        "    print(p.pid, flush=True)\n"
        "    time.sleep(120)\n"
    )
    ready = tmp_path / "ready"
    parent = subprocess.Popen([sys.executable, str(script), str(ready)], stdout=subprocess.PIPE, text=True,
                              cwd=Path(__file__).resolve().parents[1])  # fmt: skip
    assert parent.stdout is not None
    child = int(parent.stdout.readline())

    def alive(pid: int) -> bool:
        try:
            state = Path(f"/proc/{pid}/stat").read_text().split(") ")[1].split()[0]
        except (FileNotFoundError, IndexError):
            return False
        return state != "Z"  # a zombie has exited (nobody reaped it yet)

    deadline = time.monotonic() + 120  # the child imports torch and mujoco first: slow on a loaded machine
    while not ready.exists() and time.monotonic() < deadline:
        time.sleep(0.1)
    assert ready.exists()
    time.sleep(1.0)
    assert alive(child)  # the watchdog does not fire while the parent lives
    os.kill(parent.pid, signal.SIGKILL)
    parent.wait()
    deadline = time.monotonic() + 10
    while alive(child) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not alive(child)


def _sleep(seconds: float) -> float:
    import time

    time.sleep(seconds)
    return seconds


def test_stopping_a_trial_pool_ends_its_running_workers():
    """After a failed trial or Ctrl-C, eval-plan --workers stops at once instead of waiting for running trials."""
    import multiprocessing as mp
    import time
    from concurrent.futures import ProcessPoolExecutor
    from multiprocessing.connection import wait

    from vtdata.eval.trials import stop_pool

    pool = ProcessPoolExecutor(2, mp_context=mp.get_context("spawn"))
    futures = [pool.submit(_sleep, 60.0) for _ in range(4)]
    while not any(f.running() for f in futures):
        time.sleep(0.05)
    workers = list(pool._processes.values())
    t0 = time.monotonic()
    stop_pool(pool)
    assert time.monotonic() - t0 < 10
    # Ended: each sentinel is readable (is_alive() races the pool's manager thread, which reaps too).
    assert len(wait([p.sentinel for p in workers], 0)) == len(workers)
    assert not any(f.done() and not f.cancelled() and f.exception() is None for f in futures)  # none finished
