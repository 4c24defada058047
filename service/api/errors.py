"""Errors as JSON: what was wrong and what is accepted, never a 500 for bad input.

Every error body has the shape of `schemas.ErrorResponse`: {"error": code, "message",
"details": [{"loc", "msg", "type", "accepted"?, "nearest"?}], "accepted"?}.
"""

from __future__ import annotations

import logging
import math
from typing import Any

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from pydantic import ValidationError
from starlette.exceptions import HTTPException as StarletteHTTPException

log = logging.getLogger("service.api")


ECHO_CHARS = 64  # at most this much of a client's input is quoted back in an error


def short(value: Any, limit: int = ECHO_CHARS) -> str:
    """A client's value as quoted in an error: its first `limit` characters (and how many more)."""
    text = str(value)
    return text if len(text) <= limit else f"{text[:limit]}... ({len(text) - limit} more characters)"


class ApiError(Exception):
    """An error the API reports as it is: status, code, message (and optional details)."""

    def __init__(self, status: int, code: str, message: str, *, details: list[dict] | None = None,
                 accepted: dict | None = None, headers: dict[str, str] | None = None) -> None:
        super().__init__(message)
        self.status, self.code, self.message = status, code, message
        self.details, self.accepted, self.headers = details or [], accepted, headers


def _plain(x: Any) -> Any:
    """JSON-safe: non-finite floats as strings, exceptions and other objects as their text."""
    if isinstance(x, float):
        return x if math.isfinite(x) else str(x)
    if isinstance(x, (str, int, bool)) or x is None:
        return x
    if isinstance(x, dict):
        return {str(k): _plain(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_plain(v) for v in x]
    return str(x)


# What a field accepts, by pydantic error type; {name} is the error's ctx value (the numbers).
_ACCEPTED = {
    "finite_number": "a finite number (no NaN or infinity)",
    "too_short": "at least {min_length} items", "too_long": "at most {max_length} items",
    "extra_forbidden": "only the documented fields (see the OpenAPI document at /openapi.json)",
    "unknown_intent": "a name from GET /v1/vocabulary", "unknown_object": "a name from GET /v1/vocabulary",
    "position_range": "three finite numbers in [-{bound}, {bound}] metres, within reach",
    "work_limit": "num_samples x keyframes <= {limit}", "string_pattern_mismatch": "a string matching {pattern}",
    "string_too_long": "at most {max_length} characters", "string_too_short": "at least {min_length} characters",
    "int_parsing": "an integer", "int_type": "an integer", "int_from_float": "an integer",
    "float_parsing": "a number", "float_type": "a number", "bool_parsing": "true or false",
    "bool_type": "true or false", "string_type": "a string", "list_type": "a list", "model_type": "an object",
    "model_attributes_type": "an object", "dict_type": "an object", "json_invalid": "a JSON object (application/json)",
    "missing": "a value (the field is required)",
}
_BOUNDS = {"greater_than_equal": ">=", "less_than_equal": "<=", "greater_than": ">", "less_than": "<"}


class _Context(dict):
    def __missing__(self, key: str) -> None:  # as ctx.get: an absent value reads None
        return None


def _accepted(err: dict) -> Any:
    ctx = err.get("ctx") or {}
    t = err.get("type", "")
    if t in _BOUNDS:
        return f"a number {_BOUNDS[t]} {next(iter(ctx.values()), '')}".strip()
    if t == "literal_error":
        return ctx.get("expected")
    template = _ACCEPTED.get(t)
    return None if template is None else template.format_map(_Context(ctx))


def validation_items(errors: list[dict], prefix: tuple = ()) -> list[dict]:
    items = []
    for e in errors:
        loc = [short(x) if isinstance(x, str) else _plain(x) for x in e.get("loc", ())]  # a key may be the client's
        item = {"loc": [*prefix, *loc], "msg": short(e.get("msg", ""), 300), "type": str(e.get("type", ""))}
        acc = _accepted(e)
        if acc is not None:
            item["accepted"] = _plain(acc)
        near = (e.get("ctx") or {}).get("nearest")
        if near:
            item["nearest"] = list(near)
        items.append(item)
    return items


def error_body(code: str, message: str, details: list[dict] | None = None, accepted: dict | None = None) -> dict:
    body: dict[str, Any] = {"error": code, "message": message, "details": details or []}
    if accepted is not None:
        body["accepted"] = _plain(accepted)
    return body


def error_response(status: int, code: str, message: str, *, details: list[dict] | None = None,
                   accepted: dict | None = None, headers: dict[str, str] | None = None) -> JSONResponse:
    return JSONResponse(error_body(code, message, details, accepted), status_code=status, headers=headers)


def request_validation_error(exc: RequestValidationError | ValidationError, prefix: tuple = ()) -> ApiError:
    errors = exc.errors()
    items = validation_items(errors, prefix)
    message = "; ".join(f"{'.'.join(str(x) for x in i['loc'])}: {i['msg']}" for i in items[:5]) or "invalid request"
    return ApiError(422, "invalid_request", message, details=items)


# The runtime's refusals by the type the API documents (a combined limit: 422 for schema-valid input).
RUNTIME_ERROR_TYPES = {"UnreachableError": "position_reach", "UnknownUploadError": "unknown_uploaded_object",
                       "ChainLimitError": "chain_limit", "ChainHandsError": "chain_hands",
                       "ChainPlaceError": "chain_place"}


def runtime_request_errors() -> tuple[type[Exception], ...]:
    """The runtime's exceptions that mean "this request cannot be served" (422), not a server fault."""
    from service.body.shape import ShapeError
    from service.runtime import RequestError

    return (RequestError, ShapeError)


def runtime_request_error(e: ValueError) -> ApiError:
    """422 for one of runtime_request_errors(), with its type, nearest names and what is accepted."""
    near = getattr(e, "nearest", None)
    detail = {"loc": ["body"], "msg": str(e), "type": RUNTIME_ERROR_TYPES.get(type(e).__name__, type(e).__name__)}
    if near:
        detail["nearest"] = list(near)
    accepted = getattr(e, "accepted", None)
    if accepted is not None:
        detail["accepted"] = accepted
    return ApiError(422, "unprocessable", str(e), details=[detail])


def malformed_json_response(details: list[dict]) -> JSONResponse:
    """400: the body is not JSON at all (a well-formed body that breaks the schema gets 422)."""
    return error_response(400, "malformed_json", "the request body is not well-formed JSON", details=details,
                          accepted={"body": "a JSON object (see MotionCreate in /openapi.json)"})


def install_error_handlers(app: FastAPI) -> None:
    @app.exception_handler(ApiError)
    async def _api_error(request: Request, exc: ApiError) -> JSONResponse:
        request.state.error_code = exc.code
        return error_response(exc.status, exc.code, exc.message, details=exc.details, accepted=exc.accepted,
                              headers=exc.headers)

    @app.exception_handler(RequestValidationError)
    async def _validation(request: Request, exc: RequestValidationError) -> JSONResponse:
        ctype = short(request.headers.get("content-type", ""))
        body_not_json = request.method in ("POST", "PUT", "PATCH") and "json" not in ctype.lower() and any(
            tuple(e.get("loc", ())) == ("body",) for e in exc.errors())
        if body_not_json:  # e.g. curl -d without -H 'Content-Type: application/json'
            request.state.error_code = "unsupported_media_type"
            return error_response(415, "unsupported_media_type", f"the request body must be JSON, sent with "
                                  f"Content-Type: application/json (got {ctype or 'no Content-Type'})",
                                  accepted={"content_type": "application/json"})
        if any(e.get("type") == "json_invalid" for e in exc.errors()):
            request.state.error_code = "malformed_json"
            return malformed_json_response([{"loc": ["body"], "msg": "the body is not well-formed JSON",
                                             "type": "json_invalid", "accepted": "a JSON object (application/json)"}])
        err = request_validation_error(exc)
        request.state.error_code = err.code
        return error_response(err.status, err.code, err.message, details=err.details)

    @app.exception_handler(StarletteHTTPException)
    async def _http(request: Request, exc: StarletteHTTPException) -> JSONResponse:
        if exc.status_code == 400:  # FastAPI's "error parsing the body" (e.g. not UTF-8)
            request.state.error_code = "malformed_json"
            return malformed_json_response([{"loc": ["body"], "msg": "the body could not be read as JSON (UTF-8)",
                                             "type": "json_invalid", "accepted": "a JSON object (application/json)"}])
        code = {404: "not_found", 405: "method_not_allowed", 406: "not_acceptable", 408: "request_timeout",
                413: "payload_too_large", 415: "unsupported_media_type"}.get(exc.status_code, "http_error")
        request.state.error_code = code
        accepted = None
        if exc.status_code == 404:
            accepted = {"endpoints": "see /docs or /openapi.json"}
        return error_response(exc.status_code, code, str(exc.detail), accepted=accepted,
                              headers=getattr(exc, "headers", None))

    @app.exception_handler(Exception)
    async def _internal(request: Request, exc: Exception) -> JSONResponse:  # a bug, never bad input
        log.exception("internal error on %s %s", request.method, request.url.path)
        request.state.error_code = "internal_error"
        return error_response(500, "internal_error", f"internal error ({type(exc).__name__}); see the server log")
