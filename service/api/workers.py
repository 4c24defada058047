"""Generation workers: a fixed set of engines that generate and render, off the event loop.

    pool = make_pool(settings)          # ProcessWorkers (default) or ThreadWorkers
    identity = pool.start()             # blocks until every worker has loaded and warmed its model
    future = pool.submit(job)           # concurrent.futures.Future -> JobResult
    future = pool.submit(job, sink=f)   # a stream (job.fmt "ndjson"): f(bytes) gets each chunk as made
    pool.cancel(job)                    # a stream's client left: the worker stops at the next keyframe
    pool.stop()

`process` (IMOS_WORKER_MODE, the default): each worker is its own process (spawned, so no torch or
onnxruntime state is forked) with its own model and one intra-op thread; a job travels over a
pipe (the spec, or a stored motion's arrays, ~50 kB) and the rendered bytes come back. The per
frame code of a generation is mostly numpy and Python, which a GIL would serialise; processes run
it on every core. `thread`: the workers are threads of the server process, each with its own
engine (tests, or a machine with one core).

A stream's chunks come back over the same pipe as ("chunk", bytes) messages ahead of its
JobResult, and the feeding thread hands each to the job's sink at once; a cancel is a job number
the server writes into the worker's shared cancel slot (a RawValue), which the worker reads at
every keyframe (a cancelled job ends with the error `cancelled`, status 499, and is not stored).

A worker that dies (or runs past JOB_TIMEOUT_S) fails its job with a 500 and is replaced; the
pool never has more jobs running than workers: admission (service.api.admission) keeps the queue.
A stream's JOB_TIMEOUT_S counts from its last chunk.
"""

from __future__ import annotations

import itertools
import logging
import os
import queue
import threading
import time
from concurrent.futures import Future
from dataclasses import dataclass, field
from typing import Any

from service.config import Settings

log = logging.getLogger("service.api")

JOB_TIMEOUT_S = 120.0  # a job that runs longer than this is a hung worker: it is killed and replaced
START_TIMEOUT_S = 900.0  # the first start may build the body model cache (1-2 min on a small CPU)
STOP_JOIN_S = 10.0  # how long stop() waits for a thread worker to finish its job


@dataclass
class Job:
    """One unit of work: generate (item None) or render a stored motion (item given)."""

    motion_id: str
    spec: dict  # MotionSpec.model_dump()
    fmt: str
    include_mesh: bool = True
    include_positions: bool = False
    prefix: str = ""
    item: Any = None  # StoredMotion: a store hit, only rendered
    timings_ms: dict[str, float] = field(default_factory=dict)  # the request's stages so far (store, queue)
    before_ms: float = 0.0  # the request's time before the job
    seq: int = 0  # the pool's number for the job (what a cancel names)
    cancelled: bool = False  # set by pool.cancel (read here; a worker process reads its cancel slot)
    skeleton: str = "game_engine"  # files: the rig they are written on
    sample: int = 0  # bvh: the sample the file holds


@dataclass
class JobResult:
    content: bytes = b""
    media_type: str = ""
    timings_ms: dict[str, float] = field(default_factory=dict)
    item: Any = None  # StoredMotion: newly generated (for the store), or the hit rendered
    generated: bool = False
    error: dict | None = None  # {"status", "code", "message", "details", "accepted"}
    worker: int = 0  # pid of the process that ran it


class WorkerCrashed(RuntimeError):
    """A worker died or hung while it ran a job (it is replaced)."""


class WorkerStartError(RuntimeError):
    """A worker could not load its model: the message is the worker's reason."""


STREAM = "ndjson"  # Job.fmt of a stream
CANCELLED = {"status": 499, "code": "cancelled", "message": "the client left; the generation was stopped"}


def run_stream(engine, job: Job, emit, cancelled) -> JobResult:
    """A stream: generate while emitting (or emit a stored motion's lines); the motion comes back."""
    from service.api.schemas import MotionSpec

    item, generated = job.item, job.item is None
    if generated:
        item = engine.stream(MotionSpec.model_validate(job.spec), job.motion_id, emit, prefix=job.prefix,
                             include_positions=job.include_positions, cancelled=cancelled)
    else:
        engine.stream_stored(item, emit, prefix=job.prefix, include_positions=job.include_positions)
    return JobResult(b"", "application/x-ndjson", {**item.timings_ms, **job.timings_ms}, item, generated,
                     worker=os.getpid())


def run_job(engine, job: Job, emit=None, cancelled=None) -> JobResult:
    """What a worker does with a job; every failure comes back as data (never raised). A stream
    (fmt "ndjson") sends its lines through emit(bytes) and stops when cancelled() turns true."""
    from service.api.errors import ApiError
    from service.api.schemas import MotionSpec
    from service.runtime.stream import StreamCancelled

    started = time.perf_counter()
    try:
        if job.fmt == STREAM:
            return run_stream(engine, job, emit or (lambda chunk: None), cancelled)
        item, generated = job.item, False
        if item is None:
            item, generated = engine.generate(MotionSpec.model_validate(job.spec), job.motion_id), True
        rendered = engine.render(item, job.fmt, include_mesh=job.include_mesh, include_positions=job.include_positions,
                                 cached=not generated, prefix=job.prefix, extra_timings=job.timings_ms,
                                 started=started, before_ms=job.before_ms, skeleton=job.skeleton, sample=job.sample)
        return JobResult(rendered.content, rendered.media_type, rendered.timings_ms, item, generated, worker=os.getpid())
    except StreamCancelled:
        return JobResult(error=dict(CANCELLED), worker=os.getpid())
    except ApiError as e:
        return JobResult(error={"status": e.status, "code": e.code, "message": e.message, "details": e.details,
                                "accepted": e.accepted}, worker=os.getpid())
    except Exception as e:  # a bug: reported as a 500, the worker carries on
        log.exception("generation worker: job %s failed", job.motion_id)
        return JobResult(error={"status": 500, "code": "internal_error", "message": f"internal error "
                                f"({type(e).__name__}); see the server log"}, worker=os.getpid())


def _load_engine(settings: Settings):
    from service.api.engine import Engine

    engine = Engine(settings, render_cache_bytes=0)  # the gateway keeps the rendered files
    engine.load()
    if not engine.ready:
        raise WorkerStartError(engine.error or "the model did not load")
    return engine


# ---- threads ------------------------------------------------------------------------------------
class ThreadWorkers:
    """`n` threads of this process, each with its own engine."""

    mode = "thread"

    def __init__(self, settings: Settings, n: int) -> None:
        self.settings, self.n = settings, n
        self._jobs: queue.SimpleQueue = queue.SimpleQueue()
        self._threads: list[threading.Thread] = []

    def start(self) -> dict:
        engines = [_load_engine(self.settings) for _ in range(self.n)]
        for i, engine in enumerate(engines):
            t = threading.Thread(target=self._serve, args=(engine,), name=f"imos-worker-{i}", daemon=True)
            t.start()
            self._threads.append(t)
        return engines[0].identity.as_dict()

    def _serve(self, engine) -> None:
        while True:
            item = self._jobs.get()
            if item is None:
                return
            job, fut, sink = item
            if fut.set_running_or_notify_cancel():
                fut.set_result(JobResult(error=dict(CANCELLED)) if job.cancelled
                               else run_job(engine, job, sink, lambda: job.cancelled))

    def submit(self, job: Job, sink=None) -> Future:
        fut: Future = Future()
        self._jobs.put((job, fut, sink))
        return fut

    def cancel(self, job: Job) -> None:
        job.cancelled = True

    def pids(self) -> list[int]:
        return [os.getpid()] * len(self._threads)

    def stop(self) -> None:
        for _ in self._threads:
            self._jobs.put(None)
        for t in self._threads:  # joined: a thread left in native code at interpreter exit can abort it
            t.join(STOP_JOIN_S)
        self._threads.clear()


# ---- processes ----------------------------------------------------------------------------------
def _worker_main(conn, settings: Settings, cancel=None) -> None:
    """The body of a worker process: load, say so, then answer jobs until the pipe closes; a
    stream's chunks go out as ("chunk", bytes) before its result. `cancel`: the shared slot
    holding the number of the job to stop."""
    for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
        os.environ.setdefault(var, str(settings.torch_threads))
    try:
        engine = _load_engine(settings)
    except Exception as e:
        conn.send(("failed", str(e) if isinstance(e, WorkerStartError) else f"{type(e).__name__}: {e}"))
        return
    conn.send(("ready", engine.identity.as_dict()))
    while True:
        try:
            job = conn.recv()
        except (EOFError, OSError, KeyboardInterrupt):
            return
        emit = lambda chunk: conn.send(("chunk", chunk))  # noqa: E731
        stop = (lambda job=job: cancel.value == job.seq) if cancel is not None else None
        conn.send(run_job(engine, job, emit, stop))


def _deliver(sink, chunk: bytes, job: Job):
    """Hand a stream's chunk on; a sink that fails (its event loop closed) gets no more, and the
    job is cancelled: the feeding thread must live on for the next job."""
    try:
        sink(chunk)
        return sink
    except Exception as e:
        log.warning("stream %s: its chunks cannot be delivered (%s); cancelling it", job.motion_id, e)
        job.cancelled = True
        return None


class _Process:
    def __init__(self, ctx, settings: Settings, index: int) -> None:
        self.conn, child = ctx.Pipe(duplex=True)
        self.cancel = ctx.RawValue("q", 0)  # the number of the job to stop (read by the worker per keyframe)
        self.proc = ctx.Process(target=_worker_main, args=(child, settings, self.cancel), name=f"imos-worker-{index}",
                                daemon=True)
        self.proc.start()
        child.close()

    def wait_ready(self, timeout: float) -> dict:
        if not self.conn.poll(timeout):
            self.kill()
            raise WorkerStartError(f"a generation worker did not load within {timeout:.0f} s")
        try:
            kind, payload = self.conn.recv()
        except (EOFError, OSError):
            self.proc.join(5)
            raise WorkerStartError(f"a generation worker exited while loading (status {self.proc.exitcode})") from None
        if kind != "ready":
            self.kill()
            raise WorkerStartError(payload)
        return payload

    def kill(self) -> None:
        if self.proc.is_alive():
            self.proc.kill()
        self.proc.join(5)
        self.conn.close()


class ProcessWorkers:
    """`n` worker processes, one thread each here to feed it (the thread blocks on the pipe, the
    event loop never does)."""

    mode = "process"

    def __init__(self, settings: Settings, n: int) -> None:
        import multiprocessing

        self.settings, self.n = settings, n
        self._ctx = multiprocessing.get_context("spawn")
        self._jobs: queue.SimpleQueue = queue.SimpleQueue()
        self._procs: list[_Process | None] = []
        self._threads: list[threading.Thread] = []
        self.identity: dict | None = None
        self.restarts = 0
        self._stopping = False
        self._seq = itertools.count(1)
        self._running: dict[int, Job] = {}  # slot -> the job it runs

    def start(self) -> dict:
        procs = [_Process(self._ctx, self.settings, i) for i in range(self.n)]
        try:
            identities = [p.wait_ready(START_TIMEOUT_S) for p in procs]
        except BaseException:
            for p in procs:
                p.kill()
            raise
        if any(i != identities[0] for i in identities):
            raise RuntimeError(f"generation workers loaded different models: {identities}")
        self.identity = identities[0]
        self._procs = list(procs)
        for i in range(self.n):
            t = threading.Thread(target=self._serve, args=(i,), name=f"imos-worker-feed-{i}", daemon=True)
            t.start()
            self._threads.append(t)
        return self.identity

    def _serve(self, i: int) -> None:
        while True:
            item = self._jobs.get()
            if item is None:
                return
            job, fut, sink = item
            if not fut.set_running_or_notify_cancel():
                continue
            if job.cancelled:
                fut.set_result(JobResult(error=dict(CANCELLED)))
                continue
            try:
                fut.set_result(self._roundtrip(i, job, sink))
            except WorkerCrashed as e:
                fut.set_exception(e)
                if not self._stopping:
                    self._respawn(i)

    def _roundtrip(self, i: int, job: Job, sink=None) -> JobResult:
        p = self._procs[i]
        if p is not None and not p.proc.is_alive():  # died while idle: replace it before its next job
            log.error("generation worker %s (pid %s) exited (status %s); starting another", i, p.proc.pid,
                      p.proc.exitcode)
            p.kill()
            self._procs[i] = p = None
            self._respawn(i)
            p = self._procs[i]
        if p is None:
            raise WorkerCrashed("the generation worker could not be restarted")
        self._running[i] = job
        try:
            p.conn.send(job)
            if job.cancelled:  # cancelled while it was being sent
                p.cancel.value = job.seq
            while True:
                if not p.conn.poll(JOB_TIMEOUT_S):
                    raise TimeoutError(f"no answer within {JOB_TIMEOUT_S:.0f} s")
                message = p.conn.recv()
                if isinstance(message, JobResult):
                    return message
                if sink is not None:  # ("chunk", bytes) of a stream
                    sink = _deliver(sink, message[1], job)
                    if sink is None:
                        p.cancel.value = job.seq
        except (EOFError, OSError, TimeoutError) as e:
            log.error("generation worker %s (pid %s) lost: %s; starting another", i, p.proc.pid, e)
            p.kill()
            self._procs[i] = None
            raise WorkerCrashed(f"the generation worker stopped ({type(e).__name__})") from None
        finally:
            self._running.pop(i, None)

    def _respawn(self, i: int) -> None:
        """A new process in slot i (this slot's feeding thread waits for it)."""
        try:
            p = _Process(self._ctx, self.settings, i)
            identity = p.wait_ready(START_TIMEOUT_S)
        except Exception as e:  # the next job on this slot fails fast and tries again
            log.error("generation worker %s could not restart: %s", i, e)
            return
        if identity != self.identity:
            log.error("a restarted generation worker loaded another model: %s", identity)
            p.kill()
            return
        self._procs[i] = p
        self.restarts += 1

    def submit(self, job: Job, sink=None) -> Future:
        job.seq = next(self._seq)
        fut: Future = Future()
        self._jobs.put((job, fut, sink))
        return fut

    def cancel(self, job: Job) -> None:
        """Stop a job: before it starts (it is never sent), or at its worker's next keyframe."""
        job.cancelled = True
        for i, running in list(self._running.items()):
            p = self._procs[i]
            if running is job and p is not None:
                p.cancel.value = job.seq

    def pids(self) -> list[int]:
        return [p.proc.pid for p in self._procs if p is not None]

    def stop(self) -> None:
        self._stopping = True
        for _ in self._threads:
            self._jobs.put(None)
        for p in self._procs:
            if p is not None:
                p.conn.close()
                p.proc.join(5)
                if p.proc.is_alive():
                    p.proc.kill()
                    p.proc.join(5)
        self._procs, self._threads = [], []


def make_pool(settings: Settings):
    cls = ProcessWorkers if settings.worker_mode == "process" else ThreadWorkers
    return cls(settings, settings.workers)
