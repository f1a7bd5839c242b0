"""Run many short fault-injected saves fast: one server process imports everything once, then forks a
fresh child per run (as ``multiprocessing``'s forkserver does), so a sweep over every file-system step of
a save pays the import of LeRobot and torch once instead of once per step.

Each child is a separate process, as a ``python -c`` child would be: it installs the fault layer itself,
dies by ``os._exit(137)`` at its step or fails with ENOSPC, and its exit status, stdout and stderr come back
as a ``subprocess.CompletedProcess``. The server forks before doing any work, so no thread pool exists yet
that a child could inherit half-locked.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

SERVER = r"""
import json, os, sys, traceback
sys.path.insert(0, {tests!r})
import faultinject, test_faults  # noqa: the imports a child would pay for: LeRobot, torch, PyAV, pyarrow
import lerobot.datasets.lerobot_dataset, vtdata.dataset.recorder  # noqa
control = sys.stdin
reply = os.fdopen(os.dup(1), "w")
print("ready", file=reply, flush=True)
for line in control:
    job = json.loads(line)
    pid = os.fork()
    if pid == 0:
        out = os.open(job["out"], os.O_WRONLY | os.O_CREAT | os.O_TRUNC)
        err = os.open(job["err"], os.O_WRONLY | os.O_CREAT | os.O_TRUNC)
        os.dup2(out, 1)
        os.dup2(err, 2)
        code = 0
        try:
            faultinject.install(at=job["at"], mode=job["mode"])
            test_faults.save_synthetic(job["root"], seed=job["seed"])
            print("steps", faultinject.STATE["count"])
        except BaseException:
            traceback.print_exc()
            code = 1
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)
    _, status = os.waitpid(pid, 0)
    print(os.waitstatus_to_exitcode(status), file=reply, flush=True)
"""


class ForkServer:
    """A server process that forks one fault-injected ``save_synthetic`` per :meth:`run`."""

    def __init__(self, tests: Path) -> None:
        self._tmp = tempfile.TemporaryDirectory(prefix="forkserver-")
        code = SERVER.format(tests=str(tests))
        self._proc = subprocess.Popen(
            [sys.executable, "-c", code], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, bufsize=1
        )
        assert self._proc.stdout is not None
        ready = self._proc.stdout.readline().strip()
        if ready != "ready":
            self.close()
            raise RuntimeError(f"fork server did not start (said {ready!r})")

    def run(self, root: Path, at: int, mode: str = "kill", seed: int = 2) -> subprocess.CompletedProcess:
        """One save of episode ``seed`` into ``root`` dying (``kill``) or failing (``enospc``) at step ``at``."""
        assert self._proc.stdin is not None and self._proc.stdout is not None
        out, err = Path(self._tmp.name) / "out", Path(self._tmp.name) / "err"
        job = {"root": str(root), "at": at, "mode": mode, "seed": seed, "out": str(out), "err": str(err)}
        self._proc.stdin.write(json.dumps(job) + "\n")
        self._proc.stdin.flush()
        line = self._proc.stdout.readline()
        if not line:
            raise RuntimeError(f"fork server died (exit {self._proc.wait()})")
        args = ["fork", json.dumps(job)]
        return subprocess.CompletedProcess(args, int(line), out.read_text(), err.read_text())

    def close(self) -> None:
        if self._proc.stdin is not None:
            self._proc.stdin.close()
        try:
            self._proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            self._proc.kill()
            self._proc.wait()
        self._tmp.cleanup()

    def __enter__(self) -> ForkServer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def available() -> bool:
    """Fork is what the server needs (POSIX)."""
    return hasattr(os, "fork")
