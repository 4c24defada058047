"""FBX export: our GLB (service/export/gltf.py, the object on the prop bone) written as binary FBX
by Blender's own exporter, in a Blender worker process (service/export/blender_worker.py).

Blender runs in its own Python: `bpy` 5.0.1 (the newest on PyPI for Python 3.11) pins numpy < 2,
which the service's lock cannot hold next to numpy 2, so it lives in `.venv-blender`
(`make blender`, pinned in requirements-blender.lock). The interpreter is, in order:
IMOS_BLENDER_PYTHON, this checkout's .venv-blender/bin/python, or the service's own Python if
it can import bpy. Without one, `FbxUnavailable` (the API answers 501, saying how to install it).

One worker per process, started on first use (~2 s), kept for later files; requests are
serialised on it (Blender is single-threaded), and a worker that dies or hangs past
`timeout_s` is killed and started again on the next request. It dies with the thread that
started it (PR_SET_PDEATHSIG, blender_worker.die_with_parent): a killed generation worker leaves
no Blender behind.
"""

from __future__ import annotations

import importlib.util
import json
import os
import queue
import subprocess
import sys
import tempfile
import threading
from collections.abc import Sequence
from pathlib import Path

from service.export.blender_worker import MARK

WORKER = Path(__file__).with_name("blender_worker.py")
REPO_BLENDER_PYTHON = Path(__file__).resolve().parents[2] / ".venv-blender" / "bin" / "python"
INSTALL_HINT = ("FBX needs Blender's Python module (bpy 5.0.1) in its own environment: run `make blender` "
                "(creates .venv-blender from requirements-blender.lock) or set IMOS_BLENDER_PYTHON to a "
                "Python that can `import bpy`")


class FbxUnavailable(RuntimeError):
    """No Python with bpy was found; the message says how to install one."""


def blender_python() -> str | None:
    """The interpreter that runs the worker, or None."""
    env = os.environ.get("IMOS_BLENDER_PYTHON", "").strip()
    if env:
        return env if os.access(env, os.X_OK) else None
    if REPO_BLENDER_PYTHON.exists():
        return str(REPO_BLENDER_PYTHON)
    if importlib.util.find_spec("bpy") is not None:
        return sys.executable
    return None


class BlenderWorker:
    """One Blender process, JSON lines in and out (blender_worker.py documents the requests)."""

    def __init__(self, python: str, timeout_s: float = 120.0) -> None:
        self.python, self.timeout_s = python, timeout_s
        self._proc: subprocess.Popen | None = None
        self._lines: queue.Queue = queue.Queue()
        self._lock = threading.Lock()

    def _start(self) -> None:
        self._proc = subprocess.Popen(
            [self.python, str(WORKER)], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
            stderr=subprocess.DEVNULL, text=True, bufsize=1,
            env={**os.environ, "IMOS_BLENDER_PARENT": str(os.getpid())})  # it dies with us (die_with_parent)
        lines = self._lines = queue.Queue()

        def pump(stream) -> None:  # Blender's own prints interleave with replies: keep them apart
            for line in stream:
                if line.startswith(MARK):
                    lines.put(line[len(MARK):])
            lines.put(None)  # the process ended

        threading.Thread(target=pump, args=(self._proc.stdout,), daemon=True).start()

    def call(self, cmd: str, **args) -> dict:
        with self._lock:
            if self._proc is None or self._proc.poll() is not None:
                self._start()
            self._proc.stdin.write(json.dumps({"cmd": cmd, **args}) + "\n")
            self._proc.stdin.flush()
            try:
                line = self._lines.get(timeout=self.timeout_s)
            except queue.Empty:
                self.close()
                raise TimeoutError(f"Blender took over {self.timeout_s:.0f} s for {cmd}") from None
            if line is None:
                self.close()
                raise RuntimeError(f"the Blender worker ({self.python}) exited during {cmd}")
        reply = json.loads(line)
        if "error" in reply:
            raise RuntimeError(f"Blender failed on {cmd}:\n{reply['error']}")
        return reply["ok"]

    def close(self) -> None:
        proc, self._proc = self._proc, None
        if proc is not None and proc.poll() is None:
            proc.kill()
            proc.wait(timeout=10)


_worker: BlenderWorker | None = None
_worker_lock = threading.Lock()


def worker() -> BlenderWorker:
    """The process's Blender worker (started on first call); FbxUnavailable without bpy."""
    global _worker
    with _worker_lock:
        python = blender_python()
        if python is None:
            raise FbxUnavailable(INSTALL_HINT)
        if _worker is None or _worker.python != python:
            if _worker is not None:
                _worker.close()
            _worker = BlenderWorker(python)
        return _worker


def available() -> bool:
    return blender_python() is not None


def glb_to_fbx(glb: bytes, fps: float) -> bytes:
    """GLB bytes (service/export/gltf.py layout) -> binary FBX bytes, the scene at `fps`."""
    with tempfile.TemporaryDirectory(prefix="imos-fbx-") as tmp:
        src, dst = Path(tmp) / "in.glb", Path(tmp) / "out.fbx"
        src.write_bytes(glb)
        worker().call("glb_to_fbx", glb=str(src), fbx=str(dst), fps=float(fps))
        return dst.read_bytes()


def motion_to_fbx(motions: Sequence, body, rest, *, fps: float, include_mesh: bool = True, object_mesh=None,
                  clip_names: Sequence[str] | None = None) -> bytes:
    """Motions -> binary FBX: the body (skinned, unless include_mesh=False), the armature with the
    prop bone, the object bound to it, one take per sample named by clip_names, at `fps`."""
    from service.export.gltf import motion_to_gltf

    worker()  # FbxUnavailable before any work
    glb = motion_to_gltf(motions, body, rest, include_mesh=include_mesh, object_mesh=object_mesh, fps=fps,
                         clip_names=clip_names)
    return glb_to_fbx(glb, fps)
