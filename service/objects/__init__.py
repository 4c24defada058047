"""GRAB's 51 objects: watertight ~300-vertex meshes in real sizes, grasp sites and functional
points, in the object frame described in `service.objects.library`."""

from service.objects.library import (
    OBJECT_LIBRARY,
    GraspSite,
    ObjectSpec,
    all_objects,
    get_object,
    object_summary,
)


def output_mesh(name: str):
    """The mesh the outputs show for an object: an upload's full mesh, else the library mesh
    (the one definition the exporters use; the grasp and the optimizer use `get_object(name).mesh`)."""
    from service.objects.store import uploaded_object

    uploaded = uploaded_object(name)
    return uploaded.full_mesh if uploaded is not None else get_object(name).mesh


__all__ = ["OBJECT_LIBRARY", "GraspSite", "ObjectSpec", "all_objects", "get_object", "object_summary", "output_mesh"]
