"""Check docker/kuberay-rayservice.yaml against KubeRay's RayService CRD without a cluster.

    python docker/check_rayservice.py CRD.yaml [docker/kuberay-rayservice.yaml]

`kubectl apply --dry-run=client` needs an API server for the kind's mapping; this validates the
RayService document against the CRD's openAPIV3Schema (KubeRay's
ray-operator/config/crd/bases/ray.io_rayservices.yaml) strictly: an unknown field is an error,
as the API server's pruning would silently drop it. Its serveConfigV2 is checked against Ray
Serve's own schema (ServeDeploySchema) where Ray is installed. Exit 1 on any problem.
"""

from __future__ import annotations

import sys
from pathlib import Path

import jsonschema
import yaml


def strict(schema):
    """Unknown properties refused wherever the schema lists properties and allows no others."""
    if isinstance(schema, dict):
        schema = {k: strict(v) for k, v in schema.items()}
        if "properties" in schema and "additionalProperties" not in schema \
                and not schema.get("x-kubernetes-preserve-unknown-fields"):
            schema["additionalProperties"] = False
        return schema
    if isinstance(schema, list):
        return [strict(v) for v in schema]
    return schema


def main(crd_path: str, manifest_path: str = "docker/kuberay-rayservice.yaml") -> int:
    crd = yaml.safe_load(Path(crd_path).read_text())
    version = next(v for v in crd["spec"]["versions"] if v["name"] == "v1")
    schema = strict(version["schema"]["openAPIV3Schema"])
    schema["properties"]["metadata"] = {"type": "object"}  # ObjectMeta: the API server's, not the CRD's
    docs = [d for d in yaml.safe_load_all(Path(manifest_path).read_text()) if d]
    services = [d for d in docs if d.get("kind") == "RayService"]
    problems = [f"{'/'.join(map(str, e.absolute_path))}: {e.message}"
                for d in services for e in jsonschema.Draft7Validator(schema).iter_errors(d)]
    for d in services:
        problems += serve_config_problems(d["spec"]["serveConfigV2"])
    for p in problems:
        print("error:", p)
    print(f"{len(services)} RayService checked against {crd['metadata']['name']} v1: "
          f"{'ok' if not problems else f'{len(problems)} problems'}")
    return 1 if problems or not services else 0


def serve_config_problems(text: str) -> list[str]:
    try:
        from ray.serve.schema import ServeDeploySchema
    except ImportError:
        print("note: Ray is not installed here; serveConfigV2 checked as YAML only")
        return [] if isinstance(yaml.safe_load(text), dict) else ["serveConfigV2 is not a YAML mapping"]
    try:
        ServeDeploySchema.model_validate(yaml.safe_load(text))
    except Exception as e:  # pydantic's ValidationError: every field that is wrong
        return [f"serveConfigV2: {e}"]
    return []


if __name__ == "__main__":
    sys.exit(main(*sys.argv[1:]))
