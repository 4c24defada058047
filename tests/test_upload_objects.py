"""Uploaded objects: reading each format, inference, the error cases, ids, the store, the
resemblance mapping, and the HTTP API end to end (upload, fetch, generate with the id)."""

from __future__ import annotations

import io
import json
import math

import numpy as np
import pytest
import trimesh

from service.objects import upload as U
from service.objects.upload import UploadError, UploadOptions, prepare
from service.objects.upload_samples import SAMPLES, as_file, mug, sample


@pytest.fixture(scope="module")
def mug_mesh() -> trimesh.Trimesh:
    return mug()


def _err(data: bytes, **options) -> UploadError:
    with pytest.raises(UploadError) as e:
        prepare(data, UploadOptions(**options))
    return e.value


# ---- formats -------------------------------------------------------------------------------------


@pytest.mark.parametrize("fmt,mm", [("glb", False), ("gltf", False), ("obj", False), ("stl", True), ("ply", True)])
def test_each_format_written_by_trimesh_gives_the_same_object(mug_mesh, fmt, mm):
    """STL and PLY are written Z-up (and here in millimetres): the defaults and the unit inference
    bring them to the same object frame as the Y-up glTF."""
    obj = prepare(as_file(mug_mesh, fmt, millimetres=mm), UploadOptions(format=fmt))
    ref = prepare(as_file(mug_mesh, "glb"), UploadOptions(format="glb"))
    assert obj.kind == "mug" and obj.inferred["units"] == ("mm" if mm else "m")
    np.testing.assert_allclose(obj.spec.extents, ref.spec.extents, atol=1e-3)
    assert obj.spec.sites[0].name == "handle" and obj.spec.sites[0].position[0] > 0.04  # the handle at +X
    assert obj.spec.mesh.vertices[:, 1].min() == pytest.approx(0.0, abs=1e-6)  # origin on the base
    assert abs(len(obj.spec.mesh.vertices) - U.TARGET_VERTICES) <= 0.1 * U.TARGET_VERTICES
    assert len(obj.full_mesh.faces) == len(trimesh.Trimesh(mug_mesh.vertices, mug_mesh.faces).faces)
    assert {"drink", "lift", "pass", "inspect", "offhand"} <= set(obj.intents)


def test_the_format_is_told_from_the_bytes(mug_mesh):
    for fmt in ("glb", "gltf", "obj", "ply"):
        assert U.sniff_format(as_file(mug_mesh, fmt)) == fmt
    assert U.sniff_format(trimesh.creation.box().export(file_type="stl")) == "stl"


def test_units_and_scale_and_up_are_honoured(mug_mesh):
    data = as_file(mug_mesh, "obj")
    small = prepare(data, UploadOptions(format="obj", scale=0.5))
    assert small.spec.extents[1] == pytest.approx(0.055, abs=1e-3)
    turned = prepare(as_file(mug_mesh, "stl"), UploadOptions(format="stl", up="+z"))
    assert turned.spec.extents[1] == pytest.approx(0.11, abs=1e-3)
    lying = prepare(data, UploadOptions(format="obj", up="+z"))  # told wrongly: the mug lies on its side
    assert lying.spec.extents[1] < 0.1


# ---- errors --------------------------------------------------------------------------------------


def test_broken_input_is_refused_with_what_is_wrong():
    assert _err(b"", format="obj").code == "empty"
    assert _err(b"this is not a mesh at all", format="obj").code in ("not_a_mesh", "empty")
    assert _err(b"\x00\x01garbage" * 10, format="glb").code == "not_a_mesh"
    flat = trimesh.Trimesh([[0, 0, 0], [0.1, 0, 0], [0, 0.1, 0], [0.1, 0.1, 0]], [[0, 1, 2], [1, 3, 2]])
    assert _err(flat.export(file_type="ply"), format="ply").code == "degenerate"
    huge = trimesh.creation.box([5.0, 3.0, 4.0])
    e = _err(huge.export(file_type="glb"), format="glb", units="m")
    assert e.code == "implausible_size" and e.status == 422 and "hand-held" in e.message
    rng = np.random.default_rng(0)
    soup = trimesh.Trimesh(rng.uniform(0, 0.1, (300, 3)), np.arange(300).reshape(100, 3), process=False)
    e = _err(soup.export(file_type="ply"), format="ply")
    assert e.code == "non_manifold" and "%" in e.message
    nan = trimesh.creation.box([0.1, 0.1, 0.1])
    text = nan.export(file_type="obj").replace("v 0.05", "v nan", 1)
    assert _err(text.encode(), format="obj").code in ("not_finite", "not_a_mesh")
    assert _err(b"x", format="fbx").status == 415
    assert _err(as_file(mug(), "glb"), format="glb", intents=("sip",)).code == "unknown_intent"


def test_a_mesh_over_the_face_limit_is_413(monkeypatch):
    from service.objects import upload_mesh

    monkeypatch.setattr(upload_mesh, "MAX_FACES", 100)  # read_mesh checks it
    e = _err(as_file(trimesh.creation.icosphere(3, 0.05), "glb"), format="glb")
    assert e.status == 413 and e.code == "too_many_faces"


def test_a_gltf_that_names_another_file_is_refused():
    """Path tricks inside the file: a glTF buffer pointing at the server's disk reads nothing."""
    doc = json.loads(trimesh.creation.box([0.05] * 3).export(file_type="gltf", embed_buffers=False)["model.gltf"])
    doc["buffers"][0]["uri"] = "../../../../etc/passwd"
    e = _err(json.dumps(doc).encode(), format="gltf")
    assert e.code == "external_reference" and "passwd" in e.message


# ---- ids and the store ---------------------------------------------------------------------------


def test_the_same_file_gives_the_same_id(mug_mesh):
    data = as_file(mug_mesh, "glb")
    a, b = prepare(data, UploadOptions(format="glb")), prepare(data, UploadOptions(format="glb", name="other"))
    assert a.id == b.id and U.ID_PATTERN.fullmatch(a.id)
    assert prepare(data, UploadOptions(format="glb", scale=0.9)).id != a.id  # other options: another object
    assert prepare(as_file(mug(radius=0.041), "glb"), UploadOptions(format="glb")).id != a.id


def test_the_store_is_bounded_atomic_and_reads_back(tmp_path, mug_mesh):
    from service.objects.store import DiskObjectStore, uploaded_object

    store = DiskObjectStore(tmp_path, max_items=2)
    objs = [prepare(as_file(s.build(), "glb"), UploadOptions(format="glb")) for s in SAMPLES[:3]]
    assert store.put(objs[0]) and not store.put(objs[0])  # the second put of one id stores nothing
    back = store.get(objs[0].id)
    assert back.kind == objs[0].kind and back.intents == objs[0].intents
    np.testing.assert_allclose(back.spec.sites[0].position, objs[0].spec.sites[0].position)
    store.put(objs[1]), store.put(objs[2])
    assert store.get(objs[0].id) is None and store.stats()["items"] == 2  # least recently used out
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(f"{o.id}.npz" for o in objs[1:])  # no temp files
    assert uploaded_object(objs[2].id, tmp_path).spec.name == objs[2].id
    assert uploaded_object("../" + objs[2].id, tmp_path) is None
    with pytest.raises(ValueError):
        store.path("../../etc/passwd")
    assert DiskObjectStore(tmp_path, max_items=2).has(objs[2].id)  # reopened: the index is rebuilt


# ---- decimation, inference and the condition -----------------------------------------------------


def test_a_million_faces_are_decimated_to_the_budget():
    """The time is measured by `imos objects bench` (decimate_1m_ms_p50), not here."""
    big = trimesh.creation.icosphere(subdivisions=8, radius=0.05)  # 1.31M faces
    assert len(big.faces) > 1_000_000
    small = U.decimate(big)
    assert abs(len(small.vertices) - U.TARGET_VERTICES) <= 0.1 * U.TARGET_VERTICES
    radius = np.linalg.norm(small.vertices - small.vertices.mean(0), axis=1)
    assert np.abs(radius - 0.05).max() < 0.004


@pytest.mark.parametrize("s", SAMPLES, ids=[s.name for s in SAMPLES])
def test_the_samples_get_their_kind_sites_points_and_intents(s):
    obj = prepare(as_file(s.build(), "glb"), UploadOptions(format="glb", name=s.name))
    assert obj.kind == s.kind
    assert obj.inferred["grasp"] == s.grasp and obj.spec.two_handed == (s.grasp == "two_hands")
    assert set(s.intents) <= set(obj.intents)
    assert obj.spec.sites and all(abs(np.linalg.norm(x.palm_normal) - 1) < 1e-6 for x in obj.spec.sites)
    if s.grasp == "two_hands":
        assert {x.hand for x in obj.spec.sites} >= {"left", "right"}
    ext = np.asarray(obj.spec.extents)
    use = obj.spec.points["use"]
    lo, hi = obj.spec.mesh.bounds
    assert np.all(use >= lo - 0.01) and np.all(use <= hi + 0.01)  # on or at the object
    if s.kind in ("tool", "stick"):
        assert ext[0] == ext.max()  # long objects along X
    if s.kind in ("mug", "vessel"):
        assert use[1] == pytest.approx(ext[1], abs=2e-3) and use[2] > 0  # the rim, on the drinking side


def test_the_condition_blends_the_nearest_library_objects():
    from service.objects import get_object
    from service.objects.resemblance import blend, library_distances, onehot
    from service.vocabulary import OBJECTS

    d = library_distances(get_object("mug").mesh)
    assert min(d, key=d.get) == "mug" and d["mug"] == pytest.approx(0.0, abs=1e-9)
    tall = prepare(as_file(mug(), "glb"), UploadOptions(format="glb"))
    drink = blend(tall.library_distances, "drink")
    assert drink[0][0] == "mug" and {o for o, _ in drink} <= {"cup", "mug", "bowl", "wineglass", "waterbottle"}
    assert sum(w for _, w in drink) == pytest.approx(1.0, abs=1e-3)
    v = onehot(tall.library_distances, "drink", OBJECTS)
    assert v.shape == (51,) and v.sum() == pytest.approx(1.0) and v[OBJECTS.index("mug")] == v.max()


def test_a_given_use_point_is_moved_into_the_object_frame(mug_mesh):
    # In the STL's Z-up millimetres, the rim's top at the mug's -Y side (which becomes +Z: the drinking side).
    obj = prepare(as_file(mug_mesh, "stl", millimetres=True), UploadOptions(format="stl", use_point=(0, -38, 110)))
    assert obj.inferred["use_point"] == "given"
    np.testing.assert_allclose(obj.spec.points["use"][1], 0.11, atol=2e-3)


# ---- the HTTP API --------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def client(tmp_path_factory):
    from fastapi.testclient import TestClient

    from service.api.app import create_app
    from service.config import get_settings

    base = get_settings()
    if not (base.model_dir / "manifest.json").is_file():
        pytest.skip(f"no model bundle at {base.model_dir}")
    settings = base.replace(store_dir=tmp_path_factory.mktemp("store"), object_dir=tmp_path_factory.mktemp("objects"),
                       worker_mode="thread", workers=1, warmup=False, object_max_upload_bytes=2_000_000)
    with TestClient(create_app(settings, load="sync"), raise_server_exceptions=False) as c:
        yield c


def test_upload_fetch_and_generate_over_http(client):
    data = as_file(sample("tall_mug").build(), "glb")
    r = client.post("/v1/objects?name=my%20mug", content=data, headers={"Content-Type": "model/gltf-binary"})
    assert r.status_code == 201, r.text
    doc = r.json()
    oid = doc["id"]
    assert doc["kind"] == "mug" and doc["name"] == "my mug" and doc["created"]
    assert doc["condition"]["by_intent"]["drink"][0]["object"] == "mug"
    assert r.headers["location"] == f"/v1/objects/{oid}"
    again = client.post("/v1/objects?filename=mug.glb", content=data)
    assert again.status_code == 200 and again.json()["id"] == oid and not again.json()["created"]
    got = client.get(f"/v1/objects/{oid}")
    assert got.status_code == 200 and got.json()["sites"] == doc["sites"]
    glb = client.get(f"/v1/objects/{oid}.glb")
    assert glb.status_code == 200 and glb.content[:4] == b"glTF"
    shown = trimesh.load(io.BytesIO(glb.content), file_type="glb", force="mesh")
    assert len(shown.faces) == doc["mesh"]["faces"] > doc["decimated"]["faces"]  # the full mesh is shown
    m = client.post("/v1/motions", json={"intent": "drink", "object": oid, "keyframes": 6, "seed": 1})
    assert m.status_code == 200, m.text
    body = m.json()
    assert body["samples"][0]["object"]["name"] == oid and body["samples"][0]["object"]["mesh"].endswith(f"{oid}.glb")
    assert "unseen_intent_object_pair" not in body["samples"][0]["flags"]
    out = client.get(body["links"]["glb"])
    assert out.status_code == 200
    scene = trimesh.load(io.BytesIO(out.content), file_type="glb")
    faces = {name: len(g.faces) for name, g in scene.geometry.items()}
    assert doc["mesh"]["faces"] in faces.values()  # the motion's glb carries the uploaded full mesh


def test_http_refusals(client):
    good = as_file(sample("dice").build(), "stl")
    for name in ("../../etc/passwd.stl", "a/b.stl", "..stl", "x\\y.stl", "a.stl\n", "a..stl", "a.fbx"):
        r = client.post("/v1/objects", params={"filename": name}, content=good)
        assert r.status_code == 422 and r.json()["details"][0]["loc"][-1] == "filename", name
    assert client.post("/v1/objects?name=../x", content=good).status_code == 422
    assert client.post("/v1/objects", content=good, headers={"Content-Type": "image/png"}).status_code == 415
    r = client.post("/v1/objects", content=b"\x01\x02 no mesh here", headers={"Content-Type": "application/octet-stream"})
    assert r.status_code == 422 and r.json()["details"][0]["type"] == "unknown_format"
    assert client.post("/v1/objects?format=obj", content=b"").status_code == 422
    r = client.post("/v1/objects?format=stl&units=km", content=good)
    assert r.status_code == 422 and r.json()["details"][0]["accepted"] == ["m", "cm", "mm", "in"]
    big = client.post("/v1/objects?format=stl", content=b"\0" * 2_000_001)
    assert big.status_code == 413
    assert client.get("/v1/objects/obj_" + "0" * 24).status_code == 404
    assert client.get("/v1/objects/obj_" + "0" * 24 + ".glb").status_code == 404
    missing = {"intent": "lift", "object": "obj_" + "0" * 24, "keyframes": 3}
    for r in (client.post("/v1/motions", json=missing), client.post("/v1/motions/stream", json=missing),
              client.get("/v1/motions.glb?intent=lift&object=obj_" + "0" * 24)):
        assert r.status_code == 422 and "no uploaded object" in r.json()["message"], r.text
        assert r.json()["details"][0]["type"] == "unknown_uploaded_object"
    r = client.post("/v1/motions", json={"intent": "lift", "object": "obj_../../etc", "keyframes": 3})
    assert r.status_code == 422


def test_uploaded_meshes_are_held_in_contact_without_penetration():
    """The issue's bar on >= 10 meshes not in the library (service/objects/upload_samples.py: trimesh
    primitives, revolved profiles, booleans), one take per natural intent through the runtime,
    measured by the evaluation's own code (`imos objects check`, benchmarks/objects.py): contact
    >= 0.95 and penetration p95 <= 5 mm overall, two-handed objects included."""
    from benchmarks.objects import check
    from service.objects import store

    saved = list(store._DIR)  # check() points this process's upload folder at its own
    try:
        out = check(samples=1)
    finally:
        store._DIR[:] = saved
    assert out["meshes"] >= 10 and out["takes"] >= out["pairs"] >= 20, out
    summary = {k: out[k] for k in ("contact", "penetration_p95_mm")}
    assert out["contact"] >= 0.95 and out["penetration_p95_mm"] <= 5.0, summary
    two_handed = [r for r in out["rows"] if r["object"] in ("beach_ball", "salad_bowl")]
    assert two_handed and min(r["contact"] for r in two_handed) >= 0.9, two_handed
