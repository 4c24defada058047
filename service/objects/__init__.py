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

__all__ = ["OBJECT_LIBRARY", "GraspSite", "ObjectSpec", "all_objects", "get_object", "object_summary"]
