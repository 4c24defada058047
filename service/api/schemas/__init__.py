"""Pydantic schemas of the HTTP API, one module per resource: `motions` (the request, its normalised
spec, the response), `streams` (the stream messages), `objects` (uploads), `vocabulary`, and
`common` (limits as published, strict number types, convention, model identity, errors, health).
The names are importable from here as well. The limits themselves are defined in service/limits.py;
the few the routers' query parameters use are passed on here as they are."""

from service.api.schemas.common import (CONVENTION_DOC, FORMATS, INTENT_SCHEMA, MOTION_ID_PATTERN, OBJECT_SCHEMA,
                                        POSITION_QUERY_PATTERN, SKELETONS, UPLOAD_ID_PATTERN, UPLOAD_ID_RE,
                                        Convention, ErrorItem, ErrorResponse, Health, ModelInfo, Readiness, Skeleton,
                                        chain_limits, limits, output_frames)
from service.api.schemas.motions import (MotionCreate, MotionResponse, MotionSpec, ObjectTrack, Sample, SegmentCreate,
                                         SegmentRange, Shape)
from service.api.schemas.objects import (ConditionNearest, ConditionWeight, MeshCounts, ObjectCondition, ObjectUpload,
                                         UploadedSite)
from service.api.schemas.streams import (StreamEndMessage, StreamFrameMessage, StreamFrameSample, StreamHeaderMessage,
                                         StreamObject)
from service.api.schemas.vocabulary import BodyInfo, IntentInfo, ObjectInfo, ShapeParam, Vocabulary
from service.limits import (FPS_DEFAULT, FPS_MAX, FPS_MIN, KEYFRAMES_DEFAULT, KEYFRAMES_MAX, KEYFRAMES_MIN,
                            SAMPLES_MAX, SEED_MAX)

__all__ = [
    "CONVENTION_DOC", "FORMATS", "INTENT_SCHEMA", "MOTION_ID_PATTERN", "OBJECT_SCHEMA", "POSITION_QUERY_PATTERN",
    "SKELETONS", "UPLOAD_ID_PATTERN", "UPLOAD_ID_RE", "Convention", "ErrorItem", "ErrorResponse", "Health",
    "ModelInfo", "Readiness", "Skeleton", "chain_limits", "limits", "output_frames",
    "MotionCreate", "MotionResponse", "MotionSpec", "ObjectTrack", "Sample", "SegmentCreate", "SegmentRange", "Shape",
    "ConditionNearest", "ConditionWeight", "MeshCounts", "ObjectCondition", "ObjectUpload", "UploadedSite",
    "StreamEndMessage", "StreamFrameMessage", "StreamFrameSample", "StreamHeaderMessage", "StreamObject",
    "BodyInfo", "IntentInfo", "ObjectInfo", "ShapeParam", "Vocabulary",
    "FPS_DEFAULT", "FPS_MAX", "FPS_MIN", "KEYFRAMES_DEFAULT", "KEYFRAMES_MAX", "KEYFRAMES_MIN", "SAMPLES_MAX",
    "SEED_MAX",
]
