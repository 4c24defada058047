"""The engine: loads the body model and the synthesizer, generates and renders motions, in one
process and one thread at a time. Each generation worker (service.api.workers) holds one; the
HTTP server reaches them through service.api.gateway; `imos generate` uses one directly with an
in-memory store (one code path for both).

States: starting -> loading -> warming -> ready, or failed (with the reason, e.g. a broken
model bundle).
"""

from __future__ import annotations

import logging
import secrets
import threading
import time
from collections import OrderedDict
from collections.abc import Callable
from pathlib import Path
from typing import Any

from service.api.documents import MEDIA_TYPES, Rendered, dumps, intent_fields, json_document, now_ms
from service.api.errors import ApiError, runtime_request_error, runtime_request_errors
from service.api.loading import BackgroundLoaded, ModelIdentity
from service.api.metrics import Metrics
from service.api.schemas import SEED_MAX, MotionCreate, MotionSpec
from service.api.store import MotionStore, StoredMotion
from service.config import Settings, apply_thread_settings
from service.motion import InvalidMotion

log = logging.getLogger("service.api")

RENDER_CACHE_BYTES = 64 * 2**20  # rendered glTF files kept in memory (per process)
REST_CACHE_SIZE = 64  # body shapes whose rest body a stream's header keeps
FIRST_FRAME_CACHE_SIZE = 64  # streamed requests (less their seed) whose grasp frame line is kept


def _first_frame_key(spec: MotionSpec, include_positions: bool) -> str | None:
    """What a stream's grasp frame depends on: the request less its seed (and the free-text wording,
    which only the header shows). None for an uploaded object (it may be deleted between requests)."""
    from service.objects.ids import is_upload_id

    if is_upload_id(spec.object):
        return None
    d = spec.model_dump(exclude={"seed", "intent_text", "intent_similarity"})
    return repr((sorted(d.items()), include_positions))


def _default_synthesizer_factory(bundle_dir: Path, body, landmarks, *, ort_threads: int = 1):
    from service.runtime import Synthesizer

    return Synthesizer(bundle_dir, body, landmarks, ort_threads=ort_threads)


_LANDMARKS: dict[int, Any] = {}


def _landmarks(body, compute):
    """The body's landmarks, computed once per body model object (the body is loaded once per process)."""
    key = id(body)
    if key not in _LANDMARKS:
        _LANDMARKS[key] = (body, compute(body))
    return _LANDMARKS[key][1]


def _fingerprint(manifest: dict) -> str:
    digest = manifest.get("manifest_sha256")
    if not digest:
        import hashlib
        import json

        digest = hashlib.sha256(json.dumps(manifest, sort_keys=True, default=str).encode()).hexdigest()
    return str(digest)[:16]


class Engine(BackgroundLoaded):
    LOAD_THREAD = "imos-model-load"

    def __init__(self, settings: Settings, *, metrics: Metrics | None = None, store: MotionStore | None = None,
                 synthesizer_factory: Callable[..., Any] | None = None,
                 render_cache_bytes: int = RENDER_CACHE_BYTES) -> None:
        self.settings = settings
        self.render_cache_bytes = render_cache_bytes
        self.metrics = metrics or Metrics()
        self._store = store
        self._factory = synthesizer_factory or _default_synthesizer_factory
        self.state = "starting"
        self.error: str | None = None
        self.load_s: float | None = None
        self.body = None
        self.landmarks = None
        self.synth = None
        self.identity: ModelIdentity | None = None
        self._rendered: OrderedDict[tuple, bytes] = OrderedDict()
        self._rendered_bytes = 0
        self._rendered_lock = threading.Lock()
        self._rests: OrderedDict[tuple, tuple] = OrderedDict()
        self._first_frames: OrderedDict[str, Any] = OrderedDict()  # key -> stream_json.FirstFrame
        self._resolver = None  # free-text intents (service.intents), loaded on the first one
        self._load_lock = threading.Lock()
        self._thread: threading.Thread | None = None

    # ---- loading ---------------------------------------------------------------------------
    def load(self) -> None:
        with self._load_lock:
            if self.state in ("ready", "failed"):
                return
            start = time.perf_counter()
            try:
                self.state = "loading"
                apply_thread_settings(self.settings)
                from service.objects.store import use_object_dir

                use_object_dir(self.settings.object_dir)  # uploaded objects, read by id (POST /v1/objects)
                from service.body import load_body_model
                from service.body.landmarks import compute_landmarks

                self.body = load_body_model(progress=False, settings=self.settings)
                self.landmarks = _landmarks(self.body, compute_landmarks)
                self.synth = self._factory(self.settings.model_dir, self.body, self.landmarks,
                                           ort_threads=self.settings.ort_threads)
                self.identity = ModelIdentity(
                    name=str(self.synth.name), version=str(self.synth.version),
                    fingerprint=_fingerprint(getattr(self.synth, "manifest", {}) or {}),
                    body_model=str(self.body.name), rig=str(self.body.rig),
                    keyframe_fps=float(getattr(self.synth, "keyframe_fps", 0.0)
                                       or (getattr(self.synth, "manifest", {}) or {}).get("keyframe_fps", 0.0)))
                if self.settings.warmup:
                    self.state = "warming"
                    self.warmup()
                self.load_s = round(time.perf_counter() - start, 3)
                self.state = "ready"
                self.metrics.ready.set(1)
                self.metrics.model_info.labels(self.identity.name, self.identity.version,
                                               self.identity.fingerprint).set(1)
                log.info("model %s %s ready in %.1f s", self.identity.name, self.identity.version, self.load_s)
            except Exception as e:  # any failure to load is reported by /readyz, not raised
                self.error = f"{type(e).__name__}: {e}"
                self.state = "failed"
                self.metrics.ready.set(0)
                log.error("model failed to load: %s", self.error)

    def warmup(self) -> None:
        """The synthesizer's own warm-up, then one full request through generation and both
        exporters, so that the first real request pays no first-call costs."""
        if hasattr(self.synth, "warmup"):
            self.synth.warmup()
        req = MotionCreate(intent="drink", object="mug", seed=0)
        spec = MotionSpec.from_request(req, 0)
        item = self._generate(spec, spec.motion_id(*self._identity_key()))
        self.render(item, "json", cached=False)
        self.render(item, "glb", cached=False)

    def _require_ready(self):
        if self.state == "failed":
            raise ApiError(503, "not_ready", f"the model failed to load: {self.error}",
                           headers={"Retry-After": "60"})
        if not self.ready:
            raise ApiError(503, "not_ready", f"the model is {self.state}; retry shortly (GET /readyz)",
                           headers={"Retry-After": "5"})
        return self.synth

    def _identity_key(self) -> tuple[str, str, str]:
        i = self.identity
        return (i.name, i.version, i.fingerprint)

    # ---- requests --------------------------------------------------------------------------
    def spec_for(self, req: MotionCreate) -> MotionSpec:
        """The request normalised; a free-text intent is resolved here (422 when it cannot be)."""
        if req.segments is not None:  # chained intents: vocabulary words
            seed = req.seed if req.seed is not None else secrets.randbelow(SEED_MAX + 1)
            return MotionSpec.from_request(req, seed)
        if self._resolver is None and not _is_intent(req.intent):
            self._resolver = load_resolver(self.settings)
        resolution = resolve_or_raise(self._resolver, req.intent, obj=req.object)
        seed = req.seed if req.seed is not None else secrets.randbelow(SEED_MAX + 1)
        return MotionSpec.from_request(req, seed, None if resolution is None else
                                       (resolution.intent, resolution.similarity))

    def motion_id(self, spec: MotionSpec) -> str:
        self._require_ready()
        return spec.motion_id(*self._identity_key())

    def _lookup(self, motion_id: str) -> tuple[StoredMotion | None, float]:
        """The stored motion (or None) and the lookup's ms; counts hits."""
        t = time.perf_counter()
        item = self.store.get(motion_id)
        store_ms = now_ms(t)
        self.metrics.stage("store_get", store_ms)
        if item is not None:
            self.metrics.store.labels("hit").inc()
        return item, store_ms

    def obtain(self, spec: MotionSpec) -> tuple[StoredMotion, bool, float]:
        """The motion for a spec: from this engine's store, else generated and stored (the CLI's
        path; the server keeps its store in the gateway). Returns (motion, cached, store lookup ms)."""
        motion_id = self.motion_id(spec)
        item, store_ms = self._lookup(motion_id)
        if item is not None:
            return item, True, store_ms
        self.metrics.store.labels("miss").inc()
        item = self._generate(spec, motion_id)
        self._put(item)
        return item, False, store_ms

    def _put(self, item: StoredMotion) -> None:
        t = time.perf_counter()
        try:
            self.store.put(item)
        except OSError as e:  # a full or read-only disk must not fail the request
            log.warning("motion store: could not keep %s: %s", item.id, e)
        self.metrics.stage("store_put", now_ms(t))

    def generate(self, spec: MotionSpec, motion_id: str) -> StoredMotion:
        """The motion of a spec (no store): what a generation worker runs for a store miss."""
        return self._generate(spec, motion_id)

    # ---- streaming ---------------------------------------------------------------------------
    def stream(self, spec: MotionSpec, motion_id: str, emit: Callable[[bytes], None], *, prefix: str = "",
               include_positions: bool = False, cancelled: Callable[[], bool] | None = None) -> StoredMotion:
        """Generate while sending: emit(bytes) gets the header line with the grasp frame (before any
        network runs), then each keyframe's output frames as soon as they exist (service.runtime.stream).
        Returns the finished motion, equal to `generate`'s; raises StreamCancelled when `cancelled()`
        turns true (checked at every keyframe). The closing line is the caller's (it stores first).

        The grasp frame depends on the request but not its seed: after a request has been streamed
        once, the same request with any seed sends its header and grasp frame from the first-frame
        cache before generating, and the generation's own frame 0 is checked against it."""
        from service.export.stream_json import FirstFrame, FrameEncoder
        from service.runtime.stream import FrameAssembler, StreamCancelled

        key = _first_frame_key(spec, include_positions)
        cached = self._first_frames.get(key) if key is not None else None
        if cached is not None:
            self._first_frames.move_to_end(key)
            frames, encoder = cached.frames.copy(), cached.encoder.copy()
            _, _, head = self._stream_header(spec, motion_id, frames.num_frames, prefix)
            emit(head + cached.chunk)
        else:
            rest, _ = self._rest_bind(spec)
            frames = FrameAssembler(spec.keyframes, self.identity.keyframe_fps, spec.fps, spec.in_place,
                                    body=self.body, rest=rest)
            rest, bind, head = self._stream_header(spec, motion_id, frames.num_frames, prefix)
            encoder = FrameEncoder(self.body, rest, spec.num_samples, spec.fps, include_positions=include_positions,
                                   bind=bind)

        def on_keyframe(t, *arrays) -> None:
            if cancelled is not None and cancelled():
                raise StreamCancelled(f"stream {motion_id} cancelled at keyframe {t}")
            if t == 0 and cached is not None:  # sent already: the generation must have made the same frame
                if not cached.matches(arrays):
                    self._first_frames.pop(key, None)
                    raise RuntimeError(f"stream {motion_id}: the grasp frame differs from the cached one sent")
                return
            chunk = encoder.lines(frames.add(t, *arrays))
            if t == 0:
                if key is not None:
                    self._first_frames[key] = FirstFrame.of(chunk, frames, encoder, arrays)
                    while len(self._first_frames) > FIRST_FRAME_CACHE_SIZE:
                        self._first_frames.popitem(last=False)
                chunk = head + chunk
            if chunk:
                emit(chunk)

        return self._generate(spec, motion_id, on_keyframe=on_keyframe)

    def stream_stored(self, item: StoredMotion, emit: Callable[[bytes], None], *, prefix: str = "",
                      include_positions: bool = False) -> None:
        """A stored motion as the same lines (header, then every frame), in batches."""
        from service.export.stream_json import FrameEncoder, stored_batches

        spec = MotionSpec.model_validate(item.spec)
        rest, bind, head = self._stream_header(spec, item.id, item.motions[0].num_frames, prefix, seed=item.seed,
                                               model=item.model)
        encoder = FrameEncoder(self.body, rest, len(item.motions), spec.fps, include_positions=include_positions,
                               bind=bind)
        emit(head)
        for batch in stored_batches(item.motions):
            emit(encoder.lines(batch))

    def _rest_bind(self, spec: MotionSpec) -> tuple[Any, tuple]:
        """The rest body of the spec's shape and its bind transforms, kept per shape (read-only)."""
        from service.body.shape import body_shape_vector
        from service.export.motion_json import bind_local

        key = tuple(spec.shape.items())
        if key not in self._rests:
            rest = self.body.rest(body_shape_vector(spec.shape, self.body.shape_params))
            self._rests[key] = (rest, bind_local(rest))
            while len(self._rests) > REST_CACHE_SIZE:
                self._rests.popitem(last=False)
        else:
            self._rests.move_to_end(key)
        return self._rests[key]

    def _stream_header(self, spec: MotionSpec, motion_id: str, num_frames: int, prefix: str, *,
                       seed: int | None = None, model: dict | None = None) -> tuple[Any, tuple, bytes]:
        """The rest body of the spec's shape, its bind transforms and the header line."""
        from service.export.stream_json import header, line

        rest, bind = self._rest_bind(spec)
        dump = spec.model_dump()
        doc = header(motion_id=motion_id, seed=spec.seed if seed is None else seed,
                     model=model or self.identity.as_dict(), spec=dump, body=self.body, bind=bind,
                     num_frames=num_frames, fps=spec.fps, object_name=spec.object, prefix=prefix,
                     intent=intent_fields(dump))
        return rest, bind, line(doc)

    def _generate(self, spec: MotionSpec, motion_id: str, on_keyframe=None) -> StoredMotion:
        synth = self.synth if self.state == "warming" else self._require_ready()
        from service.runtime import MotionRequest

        req = MotionRequest(
            intent=spec.intent, object=spec.object, shape=dict(spec.shape),
            object_position=None if spec.object_position is None else tuple(spec.object_position),
            hands=spec.hands, keyframes=spec.keyframes, fps=spec.fps, seed=spec.seed,
            num_samples=spec.num_samples, in_place=spec.in_place)
        t = time.perf_counter()
        run = synth.generate
        if spec.segments:  # chained intents (service/runtime/chain.py)
            from service.runtime.chain import Segment, generate_chain

            chain = [Segment(**s) for s in spec.segments]
            run = lambda r, **kw: generate_chain(synth, r, chain, **kw)  # noqa: E731
        try:
            result = run(req) if on_keyframe is None else run(req, on_keyframe=on_keyframe)
        except _stream_cancelled():
            self.metrics.generations.labels("cancelled").inc()
            raise
        except runtime_request_errors() as e:  # the runtime's request errors (unknown names, out of reach, ...)
            self.metrics.generations.labels("rejected").inc()
            raise runtime_request_error(e) from e
        except Exception:
            self.metrics.generations.labels("failed").inc()
            raise
        generate_ms = now_ms(t)
        motions = list(result.motions)
        try:
            if len(motions) != spec.num_samples:
                raise InvalidMotion(f"{len(motions)} samples for {spec.num_samples} asked")
            for m in motions:
                m.validate()
        except InvalidMotion as e:  # never present a broken result as whole
            self.metrics.generations.labels("failed").inc()
            raise ApiError(500, "generation_failed", f"the model produced an invalid motion ({e})") from e
        stages = {_stage_name(k): round(float(v), 3) for k, v in (getattr(result, "timings", None) or {}).items()}
        timings = {**stages, "generate": generate_ms}
        for k, v in stages.items():
            self.metrics.stage(k, v)
        self.metrics.stage("generate", generate_ms)
        self.metrics.generations.labels("ok").inc()
        self.metrics.samples.inc(len(motions))
        return StoredMotion(id=motion_id, spec=spec.model_dump(), seed=int(result.seed if getattr(
            result, "seed", None) is not None else spec.seed), model=self.identity.as_dict(), motions=motions,
            timings_ms=timings, keyframe_fps=getattr(result, "keyframe_fps", None))

    # ---- rendering -------------------------------------------------------------------------
    def render(self, item: StoredMotion, fmt: str, *, include_mesh: bool = True, include_positions: bool = False,
               cached: bool = False, prefix: str = "", extra_timings: dict[str, float] | None = None,
               started: float | None = None, before_ms: float = 0.0, skeleton: str = "game_engine",
               sample: int = 0) -> Rendered:
        """The motion as JSON (bytes of the API document) or glTF. `started`: perf_counter (of
        this process) when the work began, for timings_ms.total (the time before serialisation),
        `before_ms` the request's time before that (another process's)."""
        from service.body.shape import body_shape_vector
        from service.export import motion_to_json

        t = time.perf_counter()
        rest = self.body.rest(body_shape_vector(item.spec["shape"], self.body.shape_params))
        fps = float(item.spec["fps"])
        if fmt == "json":
            doc = motion_to_json(item.motions, self.body, rest, include_positions=include_positions, fps=fps)
            export_ms = now_ms(t)
            self.metrics.stage("export_json", export_ms)
            timings = {**item.timings_ms, **(extra_timings or {}), "export": export_ms}
            if started is not None:
                timings["total"] = round(before_ms + now_ms(started), 3)
            body = json_document(item, doc, cached=cached, prefix=prefix, timings=timings)
            return Rendered(dumps(body), MEDIA_TYPES["json"], timings)
        if fmt not in ("glb", "gltf", "fbx", "bvh"):
            raise ValueError(f"format {fmt!r}")
        key = (item.id, fmt, bool(include_mesh), skeleton, sample)
        with self._rendered_lock:
            content = self._rendered.get(key)
            if content is not None:
                self._rendered.move_to_end(key)
        if content is None:
            content = self._export_file(item, fmt, rest, fps, include_mesh, skeleton, sample)
            self._remember(key, content)
        export_ms = now_ms(t)
        self.metrics.stage(f"export_{fmt}", export_ms)
        return Rendered(content, MEDIA_TYPES[fmt], {**item.timings_ms, **(extra_timings or {}), "export": export_ms})

    def _export_file(self, item: StoredMotion, fmt: str, rest, fps: float, include_mesh: bool, skeleton: str,
                     sample: int) -> bytes:
        """glb, gltf, fbx or bvh bytes of a stored motion on `skeleton`; FBX without Blender is a 501."""
        from service.export import FbxUnavailable, export_file
        from service.export.names import clip_name
        from service.objects import output_mesh

        spec = item.spec
        if fmt == "bvh" and not 0 <= sample < len(item.motions):  # a combined limit (sample < num_samples)
            raise ApiError(422, "invalid_request", f"sample {sample} is not below num_samples {len(item.motions)}",
                           details=[{"loc": ["query", "sample"], "msg": "out of range", "type": "sample_range"}],
                           accepted={"sample": f"0 .. {len(item.motions) - 1}"})
        names = [clip_name(spec["intent"], spec["object"], item.seed, i) for i in range(len(item.motions))]
        try:
            return export_file(fmt, item.motions, self.body, rest, fps=fps, include_mesh=include_mesh,
                               skeleton=skeleton, sample=sample, clip_names=names,
                               object_mesh=output_mesh(item.motions[0].object_name),  # an upload's full mesh
                               cache_dir=self.settings.anny_cache_dir)
        except FbxUnavailable as e:
            raise ApiError(501, "fbx_unavailable", str(e), accepted={"format": ["json", "glb", "gltf", "bvh"]}) from None

    def _remember(self, key: tuple, content: bytes) -> None:
        """Keep a rendered glTF (deterministic for its id and options) in a small LRU cache,
        so that fetching a motion again skips the export."""
        with self._rendered_lock:
            self._rendered[key] = content
            self._rendered_bytes += len(content)
            while self._rendered and self._rendered_bytes > self.render_cache_bytes:
                _, old = self._rendered.popitem(last=False)
                self._rendered_bytes -= len(old)


def _is_intent(text: str) -> bool:
    from service.vocabulary import INTENTS

    return text in INTENTS


def load_resolver(settings: Settings):
    """The free-text intent resolver, or the reason it is unavailable (a string)."""
    from service.intents import IntentResolver, TextEncoder, TextEncoderError

    try:
        return IntentResolver(TextEncoder(settings.text_encoder_dir, threads=settings.ort_threads),
                              settings.intent_min_similarity)
    except (TextEncoderError, OSError, ImportError, ValueError, RuntimeError) as e:
        log.warning("free-text intents unavailable: %s", e)
        return f"{type(e).__name__}: {e}"


def resolve_or_raise(resolver, text: str, loc: str = "body", obj: str | None = None):
    """None for a vocabulary word (as it is: no encoder call); the Resolution of free text (among the
    intents that fit the object); a 422 ApiError when no intent is near enough, or free text is
    unavailable (`resolver` is the reason)."""
    from service.intents import IntentUnresolved

    if _is_intent(text):
        return None
    if resolver is None or isinstance(resolver, str):
        raise intent_unavailable_error(text, resolver or "the text encoder is not loaded", loc)
    try:
        return resolver.resolve(text, obj)
    except IntentUnresolved as e:
        raise intent_unresolved_error(e, loc) from None


def intent_unresolved_error(e, loc: str = "body") -> ApiError:
    """422: the nearest intents by meaning (with their scores), after any spelled alike (a typo)."""
    import difflib

    from service.api.errors import short
    from service.vocabulary import INTENTS

    spelled = difflib.get_close_matches(e.text.strip().lower(), INTENTS, n=3, cutoff=0.6)
    scores = [{"intent": i, "similarity": s} for i, s in e.nearest]
    msg = (f"no intent is near enough {short(e.text)!r}: the nearest is "
           + (f"{e.nearest[0][0]} at a cosine similarity of {e.nearest[0][1]:.2f}" if e.nearest else "none")
           + f", {e.threshold:.2f} is needed (IMOS_INTENT_MIN_SIMILARITY)"
           + (f"; {e.reason}" if getattr(e, "reason", "") else "")
           + (f"; spelled alike: {', '.join(spelled)}" if spelled else "")
           + "; say it another way, or use a word of GET /v1/vocabulary")
    nearest = spelled + [i for i, _ in e.nearest if i not in spelled]
    return ApiError(422, "unresolved_intent", msg, details=[{
        "loc": [loc, "intent"], "msg": msg, "type": "intent_unresolved", "nearest": nearest,
        "scores": scores, "accepted": f"an intent word, or text with a cosine similarity >= {e.threshold:.2f} to one"}],
        accepted={"min_similarity": e.threshold})


def intent_unavailable_error(text: str, reason: str, loc: str = "body") -> ApiError:
    from service.api.errors import short
    from service.vocabulary import INTENTS, nearest

    near = nearest(text.strip().lower(), INTENTS)
    msg = (f"unknown intent {short(text)!r}; nearest valid names: {', '.join(near)}; free text is unavailable on "
           f"this server ({short(reason, 200)})")
    return ApiError(422, "invalid_request", msg, details=[{"loc": [loc, "intent"], "msg": msg, "type": "unknown_intent",
                                                           "nearest": near}])


def _stream_cancelled() -> type[Exception]:
    from service.runtime.stream import StreamCancelled

    return StreamCancelled


def _stage_name(key: str) -> str:
    """A runtime timing key ("grasp_ms", "total_ms") as a stage name ("generate.grasp")."""
    key = str(key)
    return "generate." + (key[:-3] if key.endswith("_ms") else key)
