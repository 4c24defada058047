"""The model bundle (docs/ARCHITECTURE.md, "Model bundle"): manifest, checksums, loading, and its errors.

A bundle is a folder:

    manifest.json            format version, body model and rig, joints and groups, T, k, dims,
                             latent sizes, vocabularies, text encoder id and intent embeddings,
                             training data id and settings, metrics, a sha256 per file and a
                             digest of the manifest itself (`manifest_sha256`)
    condition_encoder.onnx   single-file ONNX graphs (no external data), dynamic batch
    arm_step.onnx
    body_step.onnx           (or whole_step.onnx for the no-decoupling ablation)

`load_bundle()` verifies everything before it creates a session, so a missing, truncated or
tampered bundle stops the service at start-up with a `BundleError` that says what is wrong,
instead of serving garbage. Only numpy and onnxruntime are needed here.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

FORMAT = "imos-bundle"
FORMAT_VERSION = 1
MANIFEST = "manifest.json"
DIGEST_KEY = "manifest_sha256"
REQUIRED_KEYS = ("format", "format_version", "name", "version", "body_model", "joint_names", "joint_groups",
                 "T", "k", "keyframe_fps", "dims", "latent", "graphs", "intents", "objects", "text_encoder",
                 "intent_embeddings", "files")


class BundleError(RuntimeError):
    """The model bundle is missing, incomplete, corrupt or of another format version."""


def file_sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def manifest_digest(manifest: dict) -> str:
    """sha256 of the manifest's canonical JSON without the digest itself."""
    body = {k: v for k, v in manifest.items() if k != DIGEST_KEY}
    return hashlib.sha256(json.dumps(body, sort_keys=True, separators=(",", ":")).encode()).hexdigest()


def write_manifest(folder: Path, manifest: dict) -> dict:
    """Record each listed file's checksum and size, the manifest digest, and write manifest.json."""
    folder = Path(folder)
    manifest = dict(manifest)
    manifest["files"] = {name: {"sha256": file_sha256(folder / name), "bytes": (folder / name).stat().st_size}
                         for name in sorted(manifest["files"])}
    manifest[DIGEST_KEY] = manifest_digest(manifest)
    (folder / MANIFEST).write_text(json.dumps(manifest, indent=1) + "\n")
    return manifest


def read_manifest(folder: Path) -> dict:
    """manifest.json, checked for its format, version, keys and digest (files not checked)."""
    folder = Path(folder)
    if not folder.is_dir():
        raise BundleError(f"model bundle not found: {folder} is not a folder (set IMOS_MODEL_DIR, or export one "
                          "with `imos export --checkpoint CKPT --out DIR`)")
    path = folder / MANIFEST
    if not path.is_file():
        raise BundleError(f"model bundle {folder} has no {MANIFEST}")
    try:
        manifest = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise BundleError(f"model bundle {folder}: {MANIFEST} is not valid JSON ({e})") from e
    if not isinstance(manifest, dict) or manifest.get("format") != FORMAT:
        raise BundleError(f"model bundle {folder}: {MANIFEST} is not an {FORMAT} manifest")
    if manifest.get("format_version") != FORMAT_VERSION:
        raise BundleError(f"model bundle {folder}: format version {manifest.get('format_version')!r}; "
                          f"this service reads version {FORMAT_VERSION} (re-export the model)")
    missing = [k for k in REQUIRED_KEYS if k not in manifest]
    if missing:
        raise BundleError(f"model bundle {folder}: {MANIFEST} lacks {missing}")
    if manifest.get(DIGEST_KEY) != manifest_digest(manifest):
        raise BundleError(f"model bundle {folder}: {MANIFEST} was modified after export (its {DIGEST_KEY} "
                          "does not match its content)")
    return manifest


def verify_bundle(folder: Path) -> dict:
    """The manifest, after checking every listed file exists with its recorded size and sha256."""
    folder = Path(folder)
    manifest = read_manifest(folder)
    graph_files = {g["file"] for g in manifest["graphs"].values()}
    unlisted = sorted(graph_files - set(manifest["files"]))
    if unlisted:
        raise BundleError(f"model bundle {folder}: graphs without a checksum in {MANIFEST}: {unlisted}")
    for name, info in manifest["files"].items():
        path = folder / name
        if not path.is_file():
            raise BundleError(f"model bundle {folder}: {name} is missing")
        size = path.stat().st_size
        if size != info.get("bytes", size):
            raise BundleError(f"model bundle {folder}: {name} has {size} bytes, the manifest says {info['bytes']} "
                              "(truncated or replaced)")
        digest = file_sha256(path)
        if digest != info.get("sha256"):
            raise BundleError(f"model bundle {folder}: checksum mismatch for {name} (sha256 {digest[:16]}..., "
                              f"the manifest says {str(info.get('sha256'))[:16]}...): the file is corrupt")
    return manifest


def check_bundle(folder: Path) -> tuple[bool, str]:
    """(ok, message) without raising, e.g. for a readiness probe or `imos` diagnostics."""
    try:
        m = verify_bundle(folder)
    except BundleError as e:
        return False, str(e)
    return True, f"{m['name']} {m['version']}"


def session_options(threads: int = 1):
    import onnxruntime as ort

    opts = ort.SessionOptions()
    opts.intra_op_num_threads = max(1, int(threads))
    opts.inter_op_num_threads = 1
    opts.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
    opts.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    opts.log_severity_level = 3
    return opts


@dataclass
class Bundle:
    """A verified bundle with one onnxruntime session per graph, created once and reused."""

    folder: Path
    manifest: dict
    sessions: dict = field(default_factory=dict)  # graph name -> onnxruntime.InferenceSession
    intent_table: np.ndarray | None = None  # (len(intents), E) float32

    @property
    def name(self) -> str:
        return str(self.manifest["name"])

    @property
    def version(self) -> str:
        return str(self.manifest["version"])

    @property
    def decoupled(self) -> bool:
        return "arm_step" in self.manifest["graphs"]


def bundle_body_name(manifest: dict) -> str:
    """The body model a bundle was trained on (`body_model.name`; bundles before the field: anny)."""
    body = manifest.get("body_model")
    return str(body.get("name", "anny")) if isinstance(body, dict) else str(body or "anny")


def check_body(manifest: dict, body, folder: Path | str = "") -> None:
    """Raise BundleError unless the bundle was trained on this body model and its skeleton.

    Anny and SMPL-X share the rig's joint names (service/body/smplx_backend.py), so the names alone
    cannot tell them apart: the manifest's `body_model.name` must be the body's."""
    want = bundle_body_name(manifest)
    if want != body.name:
        raise BundleError(
            f"model bundle {folder} was trained on the {want!r} body model, but the service runs {body.name!r}; "
            f"set IMOS_BODY_BACKEND={want} (SMPL-X also needs IMOS_SMPLX_MODEL) or serve a bundle trained "
            f"on {body.name!r}")
    if tuple(manifest["joint_names"]) != tuple(body.joint_names):
        raise BundleError(f"model bundle {folder} was made for another skeleton than the body model's ({want})")


def load_bundle(folder: Path, ort_threads: int = 1) -> Bundle:
    """Verify the bundle, then create its sessions (raises BundleError)."""
    import onnxruntime as ort

    folder = Path(folder)
    manifest = verify_bundle(folder)
    graphs = manifest["graphs"]
    need = {"condition_encoder"} | ({"arm_step", "body_step"} if "arm_step" in graphs else {"whole_step"})
    if not need <= set(graphs):
        raise BundleError(f"model bundle {folder}: graphs {sorted(need - set(graphs))} are missing from the manifest")
    table = np.asarray(manifest["intent_embeddings"], dtype=np.float32)
    if table.shape != (len(manifest["intents"]), manifest["dims"]["text_dim"]):
        raise BundleError(f"model bundle {folder}: intent_embeddings has shape {table.shape}, expected "
                          f"({len(manifest['intents'])}, {manifest['dims']['text_dim']})")
    opts = session_options(ort_threads)
    sessions = {}
    for name in sorted(need):
        spec = graphs[name]
        try:
            sess = ort.InferenceSession(str(folder / spec["file"]), sess_options=opts,
                                        providers=["CPUExecutionProvider"])
        except Exception as e:  # onnxruntime raises its own exception types
            raise BundleError(f"model bundle {folder}: onnxruntime cannot load {spec['file']}: {e}") from e
        got = [i.name for i in sess.get_inputs()]
        if got != list(spec["inputs"]):
            raise BundleError(f"model bundle {folder}: {spec['file']} has inputs {got}, the manifest says "
                              f"{list(spec['inputs'])}")
        sessions[name] = sess
    return Bundle(folder=folder, manifest=manifest, sessions=sessions, intent_table=table)
