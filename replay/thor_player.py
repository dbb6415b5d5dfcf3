"""The AI2-THOR 2.1.0 Unity player of one process: started once, every call under a deadline, never leaked.

ai2thor 2.1.0 waits for its player without a limit (``server.queue_get`` loops forever), so a
crashed or wedged player would stall a run with no message. Here each call runs in a helper
thread that the caller watches: when the player process has exited, or has not answered within
the deadline, it is killed and :class:`PlayerFailure` says which. :class:`~replay.thor.ThorBackend`
then starts a fresh player and retries the episode once.

Lifetime: the player is a child of the process that started it and dies with it
(``PR_SET_PDEATHSIG``, Linux), whatever way that process ends. Every live player of a process is
also closed on a clean way out: ``atexit`` (the main process),
:func:`qagen.plumbing.executor.on_worker_exit` (pool workers leave through ``os._exit``, which skips
atexit but runs these, also when a signal stops them mid-episode) and SIGTERM (made a clean
exit when nobody else handles it). Starts are serialised across processes by a file lock,
so the first start downloads and unpacks the build once.
"""

from __future__ import annotations

import contextlib
import ctypes
import ctypes.util
import fcntl
import importlib.metadata
import importlib.util
import os
import queue
import signal
import subprocess
import threading
import time
import uuid
import weakref
from collections.abc import Callable
from pathlib import Path
from typing import Any

PR_SET_PDEATHSIG = 1
RESET_FACTOR = 6  # loading a scene takes longer than one action
START_FACTOR = 30  # starting the player (not the download: that has no deadline)


def package_problem(ai2thor_version: str, werkzeug_version: str) -> str | None:
    """What is wrong with the installed ``thor`` extra, or None. Reads metadata only (fast)."""
    hint = "pip install 'qagen[thor]' (ai2thor==2.1.0, flask<2.1, Werkzeug==2.0.3)"
    if importlib.util.find_spec("ai2thor") is None:
        return f"ai2thor is not installed: {hint}"
    try:
        have = importlib.metadata.version("ai2thor")
    except importlib.metadata.PackageNotFoundError:
        have = "of unknown version"
    if have != ai2thor_version:
        return f"ai2thor {have} is installed; ALFRED's episodes need ai2thor=={ai2thor_version}: {hint}"
    for pkg, want in (("flask", None), ("Werkzeug", werkzeug_version)):
        try:
            got = importlib.metadata.version(pkg)
        except importlib.metadata.PackageNotFoundError:
            return f"{pkg} is not installed (ai2thor 2.1.0's server needs it): {hint}"
        if want is not None and got != want:
            return f"{pkg} {got} is installed; ai2thor 2.1.0 wants {pkg}=={want} (newer breaks its socket)"
    return None


class PlayerFailure(RuntimeError):
    """The Unity player crashed, hung or lost its socket; a fresh player may follow the episode."""


def _die_with_parent() -> None:  # runs in the forked child, before exec
    name = ctypes.util.find_library("c")
    if name and hasattr(os, "getppid"):
        ctypes.CDLL(name, use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGKILL)


def _controller_class() -> type:
    from ai2thor.controller import Controller  # the optional extra

    class _Controller(Controller):
        """2.1.0's controller, starting its player as a child that dies with this process."""

        proc: subprocess.Popen | None = None

        def _start_unity_thread(self, env, width, height, host, port, image_name):
            # 2.1.0's own version, less docker, plus the death signal and a handle on the process.
            env["AI2THOR_CLIENT_TOKEN"] = self.server.client_token = str(uuid.uuid4())
            env["AI2THOR_HOST"] = host
            env["AI2THOR_PORT"] = str(port)
            env["AI2THOR_SERVER_SIDE_SCREENSHOT"] = "False" if self.headless else "True"
            command = self.unity_command(width, height, headless=self.headless)
            self.proc = subprocess.Popen(command, env=env, preexec_fn=_die_with_parent)
            self.unity_pid = self.proc.pid
            self.proc.wait()

    return _Controller


# -- the process-level registry -------------------------------------------------------------
_LIVE: weakref.WeakSet[Player] = weakref.WeakSet()
_HOOKED: set[int] = set()  # pids whose exit hooks are installed (a forked child installs its own)


def close_all() -> None:
    """Close every player this process started (idempotent; a forked child's copies are the parent's)."""
    for p in list(_LIVE):
        if p.owner == os.getpid():
            p.close()


def _on_sigterm(signum: int, frame: Any) -> None:
    raise SystemExit(128 + signum)  # unwinds through finally blocks and Finalize hooks


def _install_hooks() -> None:
    if os.getpid() in _HOOKED:
        return
    _HOOKED.add(os.getpid())
    import atexit

    from qagen.plumbing.executor import on_worker_exit

    atexit.register(close_all)
    # a pool worker stopped by a signal mid-episode leaves through the executor's exit hooks
    on_worker_exit(close_all)
    if threading.current_thread() is threading.main_thread():
        with contextlib.suppress(ValueError, OSError):
            if signal.getsignal(signal.SIGTERM) == signal.SIG_DFL:
                signal.signal(signal.SIGTERM, _on_sigterm)


def _stop(ctl: Any) -> None:
    """2.1.0's ``stop``, also after a call was cut short (a stop signal mid-step).

    ``stop`` puts ``{}`` in the one-slot response queue, then SIGTERMs the player. A call cut
    short before the server took its action leaves that action there, or puts it a moment later
    from its own thread; ``stop`` then failed on the full queue (``queue.Full``) before the
    SIGTERM, and the player was killed instead of stopped (tests/replay/test_thor_run.py, about
    one run in fifty). The player is closing, so that action is dropped."""
    slot = getattr(ctl, "response_queue", None) or queue.Queue()  # a test's fake controller has none
    with contextlib.suppress(queue.Empty):
        slot.get_nowait()
    try:
        ctl.stop()
    except queue.Full:  # the cut-short call put its action just now; it puts no other
        with contextlib.suppress(queue.Empty):  # (unless the server took it meanwhile)
            slot.get_nowait()
        ctl.stop()


def _shut(wsgi_server: Any) -> None:
    wsgi_server.shutdown()
    wsgi_server.server_close()  # 2.1.0's stop() leaves the port bound


@contextlib.contextmanager
def _start_lock():
    lock = Path.home() / ".ai2thor" / "qagen-start.lock"  # next to the build ai2thor downloads
    lock.parent.mkdir(parents=True, exist_ok=True)
    with open(lock, "a") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


class Player:
    """One controller and its player; ``reset``/``step`` return the event's metadata."""

    def __init__(self, controller: Any, timeout: float, owned: bool = True):
        self.ctl = controller
        self.timeout = float(timeout)
        self.owned = owned
        self.owner = os.getpid()  # a forked child inherits this object, never the player
        self.calls = 0
        _install_hooks()
        _LIVE.add(self)

    @classmethod
    def start(
        cls,
        x_display: str | None,
        local_executable_path: str | None,
        quality: str,
        screen: int,
        timeout: float,
    ) -> Player:
        ctl = _controller_class()(quality=quality)
        if local_executable_path is not None:
            ctl.local_executable_path = str(local_executable_path)
        player = cls(ctl, timeout)
        disp = x_display.lstrip(":") if x_display else None  # ai2thor prepends ":" itself
        try:
            with _start_lock():
                if local_executable_path is None:
                    ctl.download_binary()  # no deadline: the build is about 500 MB
                player._call(
                    "start",
                    lambda: ctl.start(
                        x_display=disp, player_screen_width=screen, player_screen_height=screen
                    ),
                    timeout * START_FACTOR,
                )
        except BaseException:
            player.close()
            raise
        return player

    @property
    def pid(self) -> int | None:
        return getattr(self.ctl, "unity_pid", None)

    def _exit_code(self) -> int | None:
        proc = getattr(self.ctl, "proc", None)
        return proc.poll() if proc is not None else None

    def _call(self, what: str, fn: Callable[[], Any], timeout: float) -> Any:
        if self.ctl is None:
            raise PlayerFailure(f"{what}: the Unity player was closed")
        box: dict[str, Any] = {}
        done = threading.Event()

        def run() -> None:
            try:
                box["value"] = fn()
            except BaseException as e:  # handed to the caller below
                box["error"] = e
            finally:
                done.set()

        threading.Thread(target=run, name="thor-call", daemon=True).start()
        end = time.monotonic() + timeout
        while not done.wait(0.05):
            code = self._exit_code()
            if code is not None:
                self.kill()
                raise PlayerFailure(f"{what}: the Unity player exited with code {code}")
            if time.monotonic() > end:
                self.kill()
                raise PlayerFailure(
                    f"{what}: no answer from the Unity player within {timeout:g} s; killed it"
                )
        if "error" in box:
            raise box["error"]
        self.calls += 1
        return box["value"]

    def reset(self, scene: str) -> dict[str, Any]:
        return self._call(
            f"reset {scene}", lambda: self.ctl.reset(scene), self.timeout * RESET_FACTOR
        ).metadata

    def step(self, call: dict[str, Any]) -> dict[str, Any]:
        return self._call(call["action"], lambda: self.ctl.step(call), self.timeout).metadata

    def kill(self) -> None:
        """Kill the player at once and release the threads waiting on it; the controller is dropped."""
        ctl, self.ctl = self.ctl, None
        _LIVE.discard(self)
        if ctl is None or not self.owned or self.owner != os.getpid():
            return
        ctl.killing_unity = True
        proc = getattr(ctl, "proc", None)
        if proc is not None and proc.poll() is None:
            proc.kill()
            with contextlib.suppress(subprocess.TimeoutExpired):
                proc.wait(5)
        for q, item in (
            (getattr(ctl, "response_queue", None), {}),
            (getattr(ctl, "request_queue", None), None),
        ):
            with contextlib.suppress(Exception):
                q.put_nowait(item)  # wakes a server handler / a caller blocked in queue_get
        server = getattr(ctl, "server", None)
        if server is not None:  # shutdown() waits for serve_forever: never on this thread
            threading.Thread(target=_shut, args=(server.wsgi_server,), daemon=True).start()

    def close(self) -> None:
        """Stop the player cleanly (2.1.0's ``stop``), killing it if that does not finish in time."""
        ctl = self.ctl
        if ctl is None:
            return
        if not self.owned or self.owner != os.getpid():
            self.ctl = None
            _LIVE.discard(self)
            return
        try:
            self._call("stop", lambda: _stop(ctl), max(self.timeout, 5.0))
        except BaseException:  # a dead or wedged player: kill is all that is left
            pass
        self.kill()


def default_workers() -> int:
    """Workers (each one Unity player) when none are asked for: one per two cores, at most 4.

    A 300x300 player keeps about one core busy (Unity) while its worker's Python and Flask server
    take another; one X display on one GPU serves a handful of such players before frames queue.
    """
    from qagen.plumbing.executor import default_workers as cores

    return max(1, min(4, cores() // 2))
