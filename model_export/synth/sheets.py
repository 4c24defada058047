"""`imos data render`: contact sheets of dataset sequences (one per intent by default)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from model_export.dataset import load_meta, load_split
from model_export.synth.render import contact_sheet
from service.body.rotations import rot6d_to_matrix


def render_dataset(folder: Path, out: Path, per_intent: int = 1, limit: int | None = None,
                   split: str = "train", columns: int = 6) -> list[Path]:
    from service.body import load_body_model
    from service.objects import get_object

    meta = load_meta(folder)
    key, full = load_split(folder, split), load_split(folder, split, full=True)
    body = load_body_model(progress=False)
    chosen: dict[int, list[int]] = {}
    for j, i in enumerate(key["intent"]):
        if len(chosen.setdefault(int(i), [])) < per_intent:
            chosen[int(i)].append(j)
    picks = [j for js in chosen.values() for j in js][:limit]
    paths = []
    for j in picks:
        intent, obj_name = meta["intents"][key["intent"][j]], meta["objects"][key["object"][j]]
        n = int(full["length"][j])
        idx = np.linspace(0, n - 1, columns).astype(int)
        rest = body.rest(torch.as_tensor(key["shape"][j]))
        rot = rot6d_to_matrix(torch.as_tensor(full["rot6d"][j][idx]))
        world = body.forward_kinematics(rest, rot[None], torch.as_tensor(full["root_transl"][j][idx])[None])
        verts = body.skin(rest, world)[0].numpy()
        obj = get_object(obj_name)
        r = rot6d_to_matrix(torch.as_tensor(full["obj_rot6d"][j][idx])).numpy()
        t = full["obj_transl"][j][idx]
        frames = [dict(body_verts=verts[c], body_faces=body.faces, obj_verts=obj.mesh.vertices @ r[c].T + t[c],
                       obj_faces=obj.mesh.faces) for c in range(columns)]
        fps = float(full["fps"][j])
        title = f"{intent} {obj_name} (s{int(key['subject'][j])})"
        paths.append(contact_sheet(frames, title, out / f"{intent}_{obj_name}_s{int(key['subject'][j])}.png",
                                   [f"{k / fps:.2f} s" for k in idx]))
    return paths
