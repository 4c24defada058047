"""An upload's bytes -> a clean triangle mesh -> the optimizer's ~300 vertices.

    sniff_format(bytes) -> format | None
    read_mesh(bytes, format) -> Trimesh     (one mesh; no external files; the face limit)
    clean(mesh) -> Trimesh                  (merged, holes filled, outward; 422 when not repairable)
    decimate(mesh) -> Trimesh               (vertex clustering for dense meshes, then quadric decimation)

Limits and the error: service/objects/upload_limits.py.
"""

from __future__ import annotations

import io
import re

import numpy as np
import trimesh

from service.objects.upload_limits import (
    CLUSTER_ABOVE_FACES,
    CLUSTER_CELLS,
    FORMATS,
    MAX_FACES,
    MAX_OPEN_EDGE_FRACTION,
    MAX_REPAIRABLE_FRACTION,
    TARGET_VERTICES,
    UploadError,
)

# ---- reading ---------------------------------------------------------------------------------------


class _NoFiles(trimesh.resolvers.Resolver):
    """A glTF or OBJ that names other files (buffers, textures, materials) gets nothing: an upload
    is one file, and no path in it may reach the server's disk."""

    def __init__(self) -> None:
        self.asked: list[str] = []

    def get(self, name):
        self.asked.append(str(name))
        raise UploadError(422, "external_reference", f"the file refers to another file ({str(name)[:80]!r}); "
                          "upload one self-contained file (glb, or glTF with embedded data: URIs)")

    def get_base(self):
        return ""

    def keys(self):
        return iter(())

    def write(self, name, data):
        raise UploadError(422, "external_reference", "the file may not write other files")

    def namespaced(self, namespace):
        return self


def sniff_format(data: bytes) -> str | None:
    """The format from the bytes alone, where they say it."""
    head = data[:512].lstrip()
    if data[:4] == b"glTF":
        return "glb"
    if head[:1] == b"{":
        return "gltf"
    if head[:4] == b"ply\n" or head[:5] == b"ply\r\n":
        return "ply"
    if head[:5].lower() == b"solid" and b"facet" in data[:2048]:
        return "stl"
    if re.search(rb"(?m)^\s*v\s+[-+0-9.eE]+\s+[-+0-9.eE]+\s+[-+0-9.eE]+", data[:65536]):
        return "obj"
    if len(data) >= 84 and len(data) == 84 + 50 * int.from_bytes(data[80:84], "little"):
        return "stl"  # binary STL: 80-byte header, count, 50 bytes a triangle
    return None


def read_mesh(data: bytes, fmt: str) -> trimesh.Trimesh:
    """The file's geometry as one triangle mesh (a scene's meshes joined, node transforms applied)."""
    if fmt not in FORMATS:
        raise UploadError(415, "unsupported_format", f"format {fmt!r} is not accepted; accepted: {', '.join(FORMATS)}")
    if not data:
        raise UploadError(422, "empty", "the upload is empty (0 bytes)")
    resolver = _NoFiles()
    try:
        loaded = trimesh.load(io.BytesIO(data), file_type=fmt, force="mesh", resolver=resolver, process=False)
    except UploadError:
        raise
    except Exception as e:  # every parser has its own errors: all mean "not a mesh of this format"
        if resolver.asked:
            raise UploadError(422, "external_reference", f"the file refers to another file "
                              f"({resolver.asked[0][:80]!r}); upload one self-contained file") from None
        raise UploadError(422, "not_a_mesh", f"not a readable {fmt} mesh ({type(e).__name__}: {str(e)[:160]})") from None
    if not isinstance(loaded, trimesh.Trimesh) or len(getattr(loaded, "faces", ())) == 0:
        raise UploadError(422, "empty", f"the {fmt} file holds no triangles")
    if len(loaded.faces) > MAX_FACES:
        raise UploadError(413, "too_many_faces", f"the mesh has {len(loaded.faces)} faces; at most {MAX_FACES} are "
                          "accepted (decimate it first)")
    v = np.asarray(loaded.vertices, np.float64)
    if not np.isfinite(v).all():
        raise UploadError(422, "not_finite", "the mesh has vertices that are not finite numbers (NaN or infinity)")
    return trimesh.Trimesh(v, np.asarray(loaded.faces, np.int64), process=False)


def clean(mesh: trimesh.Trimesh) -> trimesh.Trimesh:
    """Duplicate vertices merged, degenerate faces dropped, holes filled and normals made
    outward; 422 when too much of the surface stays open or non-manifold."""
    m = trimesh.Trimesh(mesh.vertices, mesh.faces, process=True, validate=True)
    m.remove_unreferenced_vertices()
    if len(m.faces) == 0:
        raise UploadError(422, "degenerate", "every triangle of the mesh has zero area")
    ext = m.extents
    if ext.min() <= 1e-9 * ext.max():
        raise UploadError(422, "degenerate", f"the mesh is flat (extents {np.round(ext, 6).tolist()}): a sheet has no "
                          "inside to grasp; upload a closed solid")
    before = open_edge_fraction(m)
    if before > MAX_REPAIRABLE_FRACTION:
        raise UploadError(422, "non_manifold", f"{100 * before:.1f} % of the mesh's edges are open or shared by more "
                          f"than two faces; at most {100 * MAX_REPAIRABLE_FRACTION:g} % can be repaired (upload a "
                          "closed surface)")
    if not m.is_watertight:
        trimesh.repair.fill_holes(m)
    trimesh.repair.fix_normals(m)
    bad = open_edge_fraction(m)
    if bad > MAX_OPEN_EDGE_FRACTION:
        raise UploadError(422, "non_manifold", f"{100 * bad:.1f} % of the mesh's edges are open or shared by more "
                          f"than two faces after repair; at most {100 * MAX_OPEN_EDGE_FRACTION:g} % is accepted "
                          "(upload a closed surface)")
    if m.is_watertight and m.volume < 0:
        m.invert()
    hull = m.convex_hull.volume if len(m.vertices) >= 4 else 0.0
    if m.is_watertight and abs(m.volume) < 1e-3 * max(hull, 1e-30):
        raise UploadError(422, "degenerate", "the surface encloses no volume (sheets or faces folded onto each "
                          "other); upload a closed solid")
    return m


def open_edge_fraction(m: trimesh.Trimesh) -> float:
    """Share of the edges not shared by exactly two faces."""
    _, counts = np.unique(m.edges_sorted, axis=0, return_counts=True)
    return float((counts != 2).sum() / max(len(counts), 1))


# ---- decimation ------------------------------------------------------------------------------------


def cluster_vertices(mesh: trimesh.Trimesh, cells: int = CLUSTER_CELLS[0]) -> tuple[np.ndarray, np.ndarray]:
    """Vertex clustering on a grid of `cells` along the longest side: each cell's vertices merged at
    their mean, collapsed and duplicated faces dropped. O(n); it brings a million faces to the
    quadric decimator's comfortable range while keeping detail finer than 300 vertices can show."""
    v, f = np.asarray(mesh.vertices), np.asarray(mesh.faces)
    cell = float(np.ptp(v, 0).max()) / cells
    q = np.floor((v - v.min(0)) / cell).astype(np.int64)
    _, inv = np.unique(q[:, 0] * (cells + 2) ** 2 + q[:, 1] * (cells + 2) + q[:, 2], return_inverse=True)
    inv = inv.reshape(-1)
    count = np.bincount(inv)
    nv = np.stack([np.bincount(inv, weights=v[:, i]) for i in range(3)], 1) / count[:, None]
    nf = inv[f]
    keep = (nf[:, 0] != nf[:, 1]) & (nf[:, 1] != nf[:, 2]) & (nf[:, 0] != nf[:, 2])
    nf = nf[keep]
    _, first = np.unique(np.sort(nf, axis=1), axis=0, return_index=True)  # faces merged onto one triple
    return nv, nf[np.sort(first)]


def decimate(mesh: trimesh.Trimesh, target_vertices: int = TARGET_VERTICES) -> trimesh.Trimesh:
    """About `target_vertices` vertices (the optimizer's budget): quadric decimation
    (fast_simplification) to 2 x target faces (a closed mesh has F = 2V - 4 for genus 0). Above
    CLUSTER_ABOVE_FACES the mesh is vertex-clustered first, on CLUSTER_CELLS cells along its longest
    side, then coarser ones while the quadric decimation stalls above 1.2 x target (it does on dense
    flat regions: a subdivided 50k-face mug stopped at 3,800 vertices after 8 s)."""
    import fast_simplification

    if len(mesh.vertices) <= target_vertices * 1.1:
        return trimesh.Trimesh(mesh.vertices, mesh.faces, process=False)
    ladder = (None,) if len(mesh.faces) <= CLUSTER_ABOVE_FACES else CLUSTER_CELLS
    for cells in ladder:
        v, f = (np.asarray(mesh.vertices), np.asarray(mesh.faces)) if cells is None else cluster_vertices(mesh, cells)
        dv, df = fast_simplification.simplify(np.ascontiguousarray(v, np.float32), np.ascontiguousarray(f, np.int32),
                                              target_count=2 * target_vertices)
        if len(dv) <= 1.2 * target_vertices:
            break
    out = trimesh.Trimesh(np.asarray(dv, np.float64), np.asarray(df, np.int64), process=True)
    out.update_faces(out.nondegenerate_faces())
    out.update_faces(out.unique_faces())
    out.remove_unreferenced_vertices()
    trimesh.repair.fix_normals(out)
    if len(out.faces) < 8:
        raise UploadError(422, "degenerate", "the mesh collapses when decimated (too thin or too small)")
    return out
