"""The server's side of generation: the motion store, admission, and the generation workers.

    gateway = Gateway(settings)       # app.state.engine; the routers reach it through deps.get_engine
    gateway.start(background=True)    # workers load and warm their models; /readyz turns 200
    served = await gateway.obtain(spec, options, gone=event, started=t0)
    stream = await gateway.open_stream(spec, options, gone=event, started=t0)   # service.api.streaming

Nothing here blocks the event loop: the store's file reads and writes run on a small thread pool
of their own, generation and rendering on the workers (service.api.workers) behind the bounded
queue and deadline of service.api.admission. States: starting -> loading -> ready, or failed.
"""

from __future__ import annotations

import asyncio
import logging
import secrets
import threading
import time
from collections import OrderedDict
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, replace
from typing import Any

from service.api.admission import Admission, ClientGone
from service.api.documents import links, now_ms
from service.api.engine import intent_unresolved_error, load_resolver, resolve_or_raise
from service.api.errors import ApiError, runtime_request_error, short
from service.api.loading import BackgroundLoaded, ModelIdentity
from service.api.metrics import Metrics
from service.api.schemas import SEED_MAX, MotionCreate, MotionSpec, output_frames
from service.api.store import MotionStore, StoredMotion
from service.api.streaming import MotionStream, StreamEnd
from service.api.workers import STREAM, Job, JobResult, WorkerCrashed, WorkerStartError, make_pool
from service.config import Settings
from service.limits import FBX_MAX_OUTPUT_FRAMES

log = logging.getLogger("service.api")

RENDERED_CACHE_BYTES = 64 * 2**20  # rendered glTF files kept here: a repeat is sent without a worker


@dataclass(frozen=True)
class RenderOptions:
    fmt: str
    include_mesh: bool = True
    include_positions: bool = False
    prefix: str = ""
    skeleton: str = "game_engine"  # files: the rig they are written on (schemas.SKELETONS)
    sample: int = 0  # bvh: the sample the file holds

    @property
    def file_key(self) -> tuple:
        """What a rendered file depends on besides the motion."""
        return (self.fmt, self.include_mesh, self.skeleton, self.sample)


@dataclass
class Served:
    content: bytes
    media_type: str
    timings_ms: dict[str, float]
    item: StoredMotion
    cached: bool


class Gateway(BackgroundLoaded):
    LOAD_THREAD = "imos-workers-start"

    def __init__(self, settings: Settings, *, metrics: Metrics | None = None, store: MotionStore | None = None,
                 pool_factory: Callable[[Settings], Any] | None = None) -> None:
        self.settings = settings
        self.metrics = metrics or Metrics()
        self._store = store
        self._pool_factory = pool_factory or make_pool
        self.pool = None
        self.admission = Admission(settings.workers, settings.queue_size, metrics=self.metrics)
        self.state = "starting"
        self.error: str | None = None
        self.load_s: float | None = None
        self.identity: ModelIdentity | None = None
        self._load_lock = threading.Lock()
        self._thread: threading.Thread | None = None
        self._io = ThreadPoolExecutor(2, thread_name_prefix="imos-store")
        self._text = ThreadPoolExecutor(1, thread_name_prefix="imos-text")  # the free-text encoder, off the loop
        self.resolver = None  # service.intents.IntentResolver, or why free text is unavailable (str)
        self._rendered: OrderedDict[tuple, tuple[bytes, str, StoredMotion]] = OrderedDict()
        self._rendered_bytes = 0

    # ---- lifecycle -------------------------------------------------------------------------------
    def load(self) -> None:
        """Start the workers (each loads and warms its model); any failure is reported by /readyz."""
        with self._load_lock:
            if self.state in ("ready", "failed"):
                return
            start = time.perf_counter()
            self.state = "loading"
            try:
                self.store  # noqa: B018  (open the store, and read its folder once, before serving)
                pool = self._pool_factory(self.settings)
                self.identity = ModelIdentity(**pool.start())
                self.pool = pool
                self.resolver = load_resolver(self.settings)
            except Exception as e:
                self.error = str(e) if isinstance(e, WorkerStartError) else f"{type(e).__name__}: {e}"
                self.state = "failed"
                self.metrics.ready.set(0)
                log.error("the generation workers did not start: %s", self.error)
                return
            self.load_s = round(time.perf_counter() - start, 3)
            self.state = "ready"
            i = self.identity
            self.metrics.ready.set(1)
            self.metrics.workers.set(self.settings.workers)
            self.metrics.model_info.labels(i.name, i.version, i.fingerprint).set(1)
            log.info("model %s %s ready on %d %s workers in %.1f s", i.name, i.version, self.settings.workers,
                     self.settings.worker_mode, self.load_s)

    def stop(self) -> None:
        with self._load_lock:
            if self.pool is not None:
                self.pool.stop()
                self.pool = None
            if self.state == "ready":
                self.state = "starting"
                self.metrics.ready.set(0)

    def _require_ready(self) -> None:
        if self.state == "failed":
            raise ApiError(503, "not_ready", f"the model failed to load: {self.error}", headers={"Retry-After": "60"})
        if not self.ready:
            raise ApiError(503, "not_ready", f"the model is {self.state}; retry shortly (GET /readyz)",
                           headers={"Retry-After": "5"})

    # ---- requests --------------------------------------------------------------------------------
    def spec_for(self, req: MotionCreate, resolution=None) -> MotionSpec:
        """The request normalised (a vocabulary intent, or `resolution` of its free text)."""
        seed = req.seed if req.seed is not None else secrets.randbelow(SEED_MAX + 1)
        return MotionSpec.from_request(req, seed, None if resolution is None else
                                       (resolution.intent, resolution.similarity))

    async def resolve(self, req: MotionCreate, loc: str = "body") -> MotionSpec:
        """spec_for with a free-text intent resolved (the encoder on its own thread; 422 when
        no intent is near enough). A vocabulary word is taken as it is, and so are chained intents."""
        await self._check_upload(req.object)
        if req.segments is not None:
            return self.spec_for(req)
        return self.spec_for(req, await self._resolve_intent(req.intent, loc, req.object))

    async def _check_upload(self, name: str) -> None:
        """422 for an upload id with no uploaded object, before the queue: the workers would refuse
        it only after waiting for a free one (26 s behind a slow file in a fuzzing run). Looked up
        in this server's settings.object_dir, the folder its workers read (not a process global)."""
        from service.objects.ids import is_upload_id
        from service.objects.store import uploaded_object
        from service.runtime.errors import UnknownUploadError
        from service.vocabulary import OBJECTS

        if is_upload_id(name) and await self._run_io(uploaded_object, name, self.settings.object_dir) is None:
            raise runtime_request_error(UnknownUploadError.missing(name, OBJECTS))

    async def _resolve_intent(self, text: str, loc: str, obj: str | None = None):
        from service.intents import IntentResolver, IntentUnresolved

        resolver = self.resolver
        if not isinstance(resolver, IntentResolver):
            return resolve_or_raise(resolver, text, loc)  # a word, or 422: free text unavailable
        try:
            hit = resolver.cached(text, obj)
        except IntentUnresolved as e:
            raise intent_unresolved_error(e, loc) from None
        if hit is not None:
            return None if hit.exact else hit
        return await asyncio.get_running_loop().run_in_executor(self._text, resolve_or_raise, resolver, text, loc, obj)

    def motion_id(self, spec: MotionSpec) -> str:
        self._require_ready()
        i = self.identity
        return spec.motion_id(i.name, i.version, i.fingerprint)

    def check_output(self, spec: MotionSpec, loc: str = "body", fmt: str | None = None) -> None:
        """422 when frames x samples of the response would pass IMOS_MAX_OUTPUT_FRAMES (for an FBX
        file, the lower FBX_MAX_OUTPUT_FRAMES of service/limits.py: Blender is slow per frame)."""
        self._require_ready()
        limit, name = self.settings.max_output_frames, "IMOS_MAX_OUTPUT_FRAMES"
        if fmt == "fbx" and FBX_MAX_OUTPUT_FRAMES < limit:
            limit, name = FBX_MAX_OUTPUT_FRAMES, "the FBX limit"
        frames = output_frames(spec.keyframes, spec.fps, self.identity.keyframe_fps)
        if frames * spec.num_samples > limit:
            msg = (f"the response would hold {frames} frames x {spec.num_samples} samples = "
                   f"{frames * spec.num_samples} frames, over the limit of {limit} ({name}); "
                   "ask for fewer samples, keyframes or a lower fps")
            raise ApiError(422, "output_too_large", msg, details=[{
                "loc": [loc], "msg": msg, "type": "output_limit",
                "accepted": f"frames x num_samples <= {limit}, frames = floor((keyframes - 1) x fps / "
                            f"{self.identity.keyframe_fps:g}) + 1"}],
                accepted={"max_output_frames": limit, "keyframe_fps": self.identity.keyframe_fps})

    async def known(self, motion_id: str) -> bool:
        """Whether this server has a record of the id (so a 304 can be true)."""
        return self.store.has_record(motion_id)

    async def obtain(self, spec: MotionSpec, options: RenderOptions, *, started: float,
                     gone: asyncio.Event | None = None) -> Served:
        """The motion for a spec, rendered: a store hit, else generated (and stored)."""
        motion_id = self.motion_id(spec)
        if (hit := self._rendered_hit(motion_id, options)) is not None:
            return hit
        item, store_ms = await self._lookup(motion_id)
        return await self._serve(motion_id, spec.model_dump(), item, options, store_ms, started, gone)

    async def fetch(self, motion_id: str, options: RenderOptions, *, started: float,
                    gone: asyncio.Event | None = None) -> Served:
        """A motion by id: from the store, else regenerated from its request record."""
        if (hit := self._rendered_hit(motion_id, options)) is not None:
            return hit
        item, store_ms = await self._lookup(motion_id)
        if item is not None:
            self._require_ready()
            if options.fmt == "fbx":  # a motion made for JSON may be over the FBX limit
                self.check_output(MotionSpec.model_validate(item.spec), loc="path", fmt="fbx")
            return await self._serve(motion_id, item.spec, item, options, store_ms, started, gone)
        record = await self._run_io(self.store.get_record, motion_id)
        if record is None:
            raise ApiError(404, "unknown_motion", f"no motion with id {motion_id} is known here; create one with "
                           "POST /v1/motions (ids are kept for a bounded time)")
        spec = self._regenerable(motion_id, record)
        if options.fmt == "fbx":
            self.check_output(spec, loc="path", fmt="fbx")
        return await self._serve(motion_id, spec.model_dump(), None, options, store_ms, started, gone)

    def _regenerable(self, motion_id: str, record: dict) -> MotionSpec:
        self._require_ready()
        model = record.get("model") or {}
        want = (model.get("name"), model.get("version"), model.get("fingerprint"))
        i = self.identity
        if want != (i.name, i.version, i.fingerprint):
            raise ApiError(410, "motion_expired", f"motion {motion_id} was made by model {short(want[0])} "
                           f"{short(want[1])} and has left the store; this server runs {i.name} {i.version}, which "
                           "cannot regenerate it: POST the request again")
        spec = MotionSpec.model_validate(record["spec"])
        if self.motion_id(spec) != motion_id:
            raise ApiError(404, "unknown_motion", f"the record of motion {motion_id} is inconsistent; "
                           "POST the request again")
        return spec

    # ---- streams ---------------------------------------------------------------------------------
    async def open_stream(self, spec: MotionSpec, options: RenderOptions, *, started: float,
                          gone: asyncio.Event | None = None) -> MotionStream:
        """A stream of the spec's motion: generated on a worker behind the same admission as
        POST /v1/motions (or a stored motion's lines), its chunks arriving as they are made."""
        motion_id = self.motion_id(spec)
        item, store_ms = None, 0.0
        if self.store.has_record(motion_id):  # the store's index is in memory: a miss costs no thread hop
            item, store_ms = await self._lookup(motion_id)
        else:
            self.metrics.store.labels("miss").inc()
        job = Job(motion_id, spec.model_dump() if item is None else item.spec, STREAM,
                  include_positions=options.include_positions, prefix=options.prefix, item=item,
                  timings_ms={"store": store_ms})
        stream = MotionStream(cancel=lambda: self.pool.cancel(job))
        stream.task = asyncio.ensure_future(self._run_stream(job, stream, options, started, gone))
        return stream

    async def _run_stream(self, job: Job, stream: MotionStream, options: RenderOptions, started: float,
                          gone: asyncio.Event | None) -> None:
        try:
            result = await self._admit(job, started, gone, sink=stream.push_threadsafe)
            self._observe(job, result)
            if result.error is not None:
                raise ApiError(**result.error)
            if result.generated:
                await self._put(result.item)
        except (ApiError, ClientGone) as e:
            stream.finish(e)
            return
        except Exception as e:  # a bug: the stream ends with an error line, the server carries on
            log.exception("stream %s failed", job.motion_id)
            stream.finish(e)
            return
        item = result.item
        stream.finish(StreamEnd({"type": "end", "id": item.id, "links": links(options.prefix, item.id),
                                 "flags": [list(m.flags) for m in item.motions], "cached": not result.generated},
                                dict(result.timings_ms)))

    async def _admit(self, job: Job, started: float, gone: asyncio.Event | None, sink=None) -> JobResult:
        """The job through admission (503 + Retry-After when refused) onto a worker."""
        queued = time.perf_counter()

        async def start() -> JobResult:
            job.timings_ms["queue"] = now_ms(queued)
            job.before_ms = now_ms(started)
            fut = self.pool.submit(job) if sink is None else self.pool.submit(job, sink=sink)
            return await asyncio.wrap_future(fut)

        deadline = time.monotonic() - (time.perf_counter() - started) + self.settings.deadline_s
        try:
            return await self.admission.run(start, deadline=deadline, gone=gone)
        except WorkerCrashed as e:
            self.metrics.generations.labels("failed").inc()
            raise ApiError(500, "worker_failed", f"{e}; retry the request", headers={"Retry-After": "1"}) from None

    # ---- the work ----------------------------------------------------------------------------------
    async def _run_io(self, fn, *args):
        return await asyncio.get_running_loop().run_in_executor(self._io, fn, *args)

    async def _lookup(self, motion_id: str) -> tuple[StoredMotion | None, float]:
        t = time.perf_counter()
        item = await self._run_io(self.store.get, motion_id)
        store_ms = now_ms(t)
        self.metrics.stage("store_get", store_ms)
        self.metrics.store.labels("hit" if item is not None else "miss").inc()
        return item, store_ms

    async def _serve(self, motion_id: str, spec: dict, item: StoredMotion | None, options: RenderOptions,
                     store_ms: float, started: float, gone: asyncio.Event | None) -> Served:
        job = Job(motion_id, spec, options.fmt, options.include_mesh, options.include_positions, options.prefix,
                  item=item, timings_ms={"store": store_ms}, skeleton=options.skeleton, sample=options.sample)
        result = await self._admit(job, started, gone)
        self._observe(job, result)
        if result.error is not None:
            raise ApiError(**result.error)
        if result.generated:
            await self._put(result.item)
        self._remember(motion_id, options, result)
        return Served(result.content, result.media_type, result.timings_ms, result.item, cached=not result.generated)

    # ---- rendered glTF files, kept in this process -----------------------------------------------
    def _rendered_hit(self, motion_id: str, options: RenderOptions) -> Served | None:
        """A glTF rendered before (deterministic for its id and options): no store read, no worker."""
        if options.fmt == "json":  # the JSON document carries this response's timings
            return None
        key = (motion_id, *options.file_key)
        hit = self._rendered.get(key)
        if hit is None:
            return None
        self._rendered.move_to_end(key)
        content, media_type, meta = hit
        self.metrics.store.labels("hit").inc()
        return Served(content, media_type, {"store": 0.0, "export": 0.0}, meta, cached=True)

    def _remember(self, motion_id: str, options: RenderOptions, result: JobResult) -> None:
        if options.fmt == "json":
            return
        key = (motion_id, *options.file_key)
        meta = replace(result.item, motions=[])  # the id, seed and spec the headers need
        old = self._rendered.pop(key, None)
        if old is not None:
            self._rendered_bytes -= len(old[0])
        self._rendered[key] = (result.content, result.media_type, meta)
        self._rendered_bytes += len(result.content)
        while self._rendered and self._rendered_bytes > RENDERED_CACHE_BYTES:
            _, (content, _, _) = self._rendered.popitem(last=False)
            self._rendered_bytes -= len(content)

    def _observe(self, job: Job, result: JobResult) -> None:
        m = self.metrics
        m.stage("queue", job.timings_ms.get("queue", 0.0))
        if result.error is not None:
            status = result.error["status"]
            m.generations.labels("cancelled" if status == 499 else "rejected" if status < 500 else "failed").inc()
            return
        t = result.timings_ms
        if result.generated:
            for k, v in t.items():
                if k == "generate" or k.startswith("generate."):
                    m.stage(k, v)
            m.generations.labels("ok").inc()
            m.samples.inc(len(result.item.motions))
        if "export" in t and job.fmt != STREAM:
            m.stage(f"export_{job.fmt}", t["export"])

    async def _put(self, item: StoredMotion) -> None:
        t = time.perf_counter()
        try:
            await self._run_io(self.store.put, item)
        except OSError as e:  # a full or read-only disk must not fail the request
            log.warning("motion store: could not keep %s: %s", item.id, e)
        self.metrics.stage("store_put", now_ms(t))
