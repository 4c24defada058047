"""The runtime: model bundles (manifest, checksums, onnxruntime sessions) and the per-frame synthesiser."""

from service.runtime.bundle import Bundle, BundleError, check_bundle, load_bundle, verify_bundle
from service.runtime.errors import (
    RequestError,
    UnknownIntentError,
    UnknownNameError,
    UnknownObjectError,
    UnreachableError,
)
from service.runtime.request import GenerationResult, MotionRequest
from service.runtime.synthesizer import Synthesizer

__all__ = ["Bundle", "BundleError", "GenerationResult", "MotionRequest", "RequestError", "Synthesizer",
           "UnknownIntentError", "UnknownNameError", "UnknownObjectError", "UnreachableError", "check_bundle",
           "load_bundle", "verify_bundle"]
