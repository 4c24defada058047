"""`imos objects bench` and `imos objects check`: uploads measured.

bench (one JSON object; medians over --repeats):
  upload_first_motion_ms_p50   a new 50k-face mesh (glb) through POST /v1/objects's own code
                               (`ingest_sync`: read, decimate, infer, store) and then its first
                               motion (`Synthesizer.generate`, drink, 1 sample, 15 keyframes, 30 fps:
                               a cold grasp for a new object), on a warm synthesizer; each repeat a
                               different file (so a new id, nothing cached)
  upload_ms_p50, first_motion_ms_p50, first_motion_grasp_ms_p50   its parts
  decimate_1m_ms_p50           `decimate` of a ~1M-face mesh to the ~300-vertex budget
  prepare_1m_ms_p50            the whole inference of that mesh (read excluded)
check (one JSON object): every sample of service/objects/upload_samples.py uploaded (glb) and
  generated for each of its natural intents (--samples per pair, seeds 0..), measured with the
  evaluation's own code (model_export/synth/check.py `SequenceMeasurer`: contact within 1 cm on
  held frames, penetration of the hand into the object per frame, the per-intent semantic check):
  contact (fraction of held frames), penetration_p95_mm, semantic_ok_frac, and per pair; with
  --library, the same for the library object each resembles most (same intent, same seeds).
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

TARGETS = {"upload_first_motion_ms_p50": 2000.0, "contact": 0.95, "penetration_p95_mm": 5.0, "semantic_ok_frac": 0.8}
DECIMATE_1M_DOC_MS = 3000.0  # the documented bound (README, "Your own objects")


def _synth():
    from service.body import load_body_model
    from service.body.landmarks import compute_landmarks
    from service.config import get_settings
    from service.runtime.synthesizer import Synthesizer

    body = load_body_model(progress=False)
    landmarks = compute_landmarks(body)
    return Synthesizer(get_settings().model_dir, body, landmarks), body, landmarks


def _ms(values: list[float]) -> float:
    return round(1000 * statistics.median(values), 1)


def bench(repeats: int = 5, faces: int = 50_000, big_faces: int = 1_000_000) -> dict:
    from service.api.routers.objects import ingest_sync
    from service.objects.store import DiskObjectStore, use_object_dir
    from service.objects.upload import UploadOptions, decimate, prepare
    from service.objects.upload_samples import as_file, dense_mug
    from service.runtime.synthesizer import MotionRequest

    synth, _, _ = _synth()
    synth.warmup()
    root = Path(tempfile.mkdtemp(prefix="imos-objects-bench-"))
    use_object_dir(root)
    store = DiskObjectStore(root)
    mesh = dense_mug(faces)
    total, upload, first, grasp = [], [], [], []
    for r in range(repeats):
        m = mesh.copy()
        m.apply_scale(1.0 + 0.01 * r)  # a different file each time: a new id, a cold grasp
        data = as_file(m, "glb")
        t0 = time.perf_counter()
        obj, created, _ = ingest_sync(store, data, UploadOptions(format="glb"))
        t1 = time.perf_counter()
        res = synth.generate(MotionRequest(intent="drink", object=obj.id, seed=0))
        t2 = time.perf_counter()
        assert created and res.motions
        total.append(t2 - t0)
        upload.append(t1 - t0)
        first.append(t2 - t1)
        grasp.append(res.timings["grasp_ms"] / 1000)
    big = dense_mug(big_faces)
    dec, prep = [], []
    for _ in range(max(1, min(repeats, 3))):
        t0 = time.perf_counter()
        small = decimate(big)
        dec.append(time.perf_counter() - t0)
    data = as_file(big, "glb")
    for _ in range(max(1, min(repeats, 3))):
        t0 = time.perf_counter()
        prepare(data, UploadOptions(format="glb"))
        prep.append(time.perf_counter() - t0)
    out = {"upload_first_motion_ms_p50": _ms(total), "upload_ms_p50": _ms(upload), "first_motion_ms_p50": _ms(first),
           "first_motion_grasp_ms_p50": _ms(grasp), "mesh_faces": int(len(mesh.faces)),
           "decimate_1m_ms_p50": _ms(dec), "prepare_1m_ms_p50": _ms(prep), "big_mesh_faces": int(len(big.faces)),
           "decimated_vertices": int(len(small.vertices)), "repeats": repeats}
    out["targets"] = {"upload_first_motion_ms_p50": TARGETS["upload_first_motion_ms_p50"],
                      "decimate_1m_ms_p50": DECIMATE_1M_DOC_MS}
    out["targets_met"] = {"upload_first_motion": out["upload_first_motion_ms_p50"] <= TARGETS["upload_first_motion_ms_p50"],
                          "decimate_1m": out["decimate_1m_ms_p50"] <= DECIMATE_1M_DOC_MS}
    return out


def check(samples: int = 5, names: list[str] | None = None, progress: bool = False, reference: bool = False) -> dict:
    from model_export.evaluate import motion_take
    from model_export.synth.check import SequenceMeasurer
    from service.objects import get_object
    from service.objects.resemblance import blend
    from service.objects.store import DiskObjectStore, use_object_dir
    from service.objects.upload import UploadOptions, prepare
    from service.objects.upload_samples import SAMPLES, as_file
    from service.runtime.synthesizer import MotionRequest

    synth, body, landmarks = _synth()
    measurer = SequenceMeasurer(body, landmarks)
    root = Path(tempfile.mkdtemp(prefix="imos-objects-check-"))
    use_object_dir(root)
    store = DiskObjectStore(root)
    rows, frames, ok, pens, sem, lib_sem = [], 0, 0, [], [], []

    def measure(motions, spec) -> tuple[int, int, list[float], list[bool]]:
        """Held frames, frames in contact, per-frame penetration (mm), semantic check per take."""
        n, good, pen, ok_ = 0, 0, [], []
        for m in motions:
            take = motion_take(m)
            q = measurer.measure(take["rot6d"], take["root_transl"], take["obj_transl"], take["obj_rot6d"],
                                 take["contact"], m.shape, spec, m_intent[0])
            n, good = n + q["contact_frames"], good + q["contact_ok"]
            pen += list(q["penetration_mm"])
            ok_.append(bool(q["semantic_ok"]))
        return n, good, pen, ok_

    m_intent = [""]
    for s in SAMPLES:
        if names and s.name not in names:
            continue
        obj = prepare(as_file(s.build(), "glb"), UploadOptions(format="glb", name=s.name))
        store.put(obj)
        for intent in s.intents:
            m_intent[0] = intent
            t0 = time.perf_counter()
            res = synth.generate(MotionRequest(intent=intent, object=obj.id, seed=0, num_samples=samples))
            row = {"object": s.name, "kind": obj.kind, "intent": intent, "seconds": round(time.perf_counter() - t0, 2),
                   "condition": blend(obj.library_distances, intent),
                   "flags": sorted({f for m in res.motions for f in m.flags})}
            r_frames, r_ok, r_pen, r_sem = measure(res.motions, obj.spec)
            row.update(contact=round(r_ok / max(r_frames, 1), 4),
                       penetration_p95_mm=round(float(np.percentile(r_pen, 95)) if r_pen else 0.0, 3),
                       semantic_ok_frac=round(float(np.mean(r_sem)), 3))
            if reference:  # the library object it resembles most, same intent and seeds
                lib = row["condition"][0][0]
                ref = synth.generate(MotionRequest(intent=intent, object=lib, seed=0, num_samples=samples))
                f2, ok2, pen2, sem2 = measure(ref.motions, get_object(lib))
                row["library"] = {"object": lib, "contact": round(ok2 / max(f2, 1), 4),
                                  "penetration_p95_mm": round(float(np.percentile(pen2, 95)) if pen2 else 0.0, 3),
                                  "semantic_ok_frac": round(float(np.mean(sem2)), 3)}
                lib_sem += sem2
            rows.append(row)
            frames, ok, pens, sem = frames + r_frames, ok + r_ok, pens + r_pen, sem + r_sem
            if progress:
                print(json.dumps(row), file=sys.stderr, flush=True)
    out = {"meshes": len({r["object"] for r in rows}), "pairs": len(rows), "takes": len(sem),
           "contact": round(ok / max(frames, 1), 4),
           "penetration_p95_mm": round(float(np.percentile(pens, 95)) if pens else 0.0, 3),
           "semantic_ok_frac": round(float(np.mean(sem)) if sem else 0.0, 4), "rows": rows}
    if reference:
        out["library_semantic_ok_frac"] = round(float(np.mean(lib_sem)) if lib_sem else 0.0, 4)
    out["targets_met"] = {"contact": out["contact"] >= TARGETS["contact"],
                          "penetration_p95_mm": out["penetration_p95_mm"] <= TARGETS["penetration_p95_mm"],
                          "semantic_ok_frac": out["semantic_ok_frac"] >= TARGETS["semantic_ok_frac"]}
    return out


def add_objects_arguments(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="objects_cmd", required=True)
    b = sub.add_parser("bench", help="upload + first motion (50k faces), 1M-face decimation: medians, JSON")
    b.add_argument("--repeats", type=int, default=5)
    b.add_argument("--faces", type=int, default=50_000)
    b.add_argument("--big-faces", type=int, default=1_000_000)
    c = sub.add_parser("check", help="contact, penetration p95 and the semantic check on the non-library samples")
    c.add_argument("--samples", type=int, default=5, help="takes per (object, intent) pair")
    c.add_argument("--only", nargs="*", default=None, help="sample names (default: all)")
    c.add_argument("--progress", action="store_true", help="each pair's row on stderr as it is done")
    c.add_argument("--library", action="store_true", help="also the library object each resembles most, same "
                   "intent and seeds (library_semantic_ok_frac, rows[].library)")


def run_objects(args: argparse.Namespace) -> int:
    if args.objects_cmd == "bench":
        out = bench(args.repeats, args.faces, args.big_faces)
    else:
        out = check(args.samples, args.only, args.progress, args.library)
    print(json.dumps(out))
    return 0
