"""Probes and metrics: /healthz (the process is alive), /readyz (model loaded and warmed), /metrics.
All run on the event loop, never behind generation (which runs on the workers)."""

from __future__ import annotations

from fastapi import APIRouter, Depends
from fastapi.responses import JSONResponse, Response

from service.api.deps import get_engine, get_metrics
from service.api.gateway import Gateway
from service.api.metrics import CONTENT_TYPE_LATEST, Metrics
from service.api.schemas import Health, Readiness

router = APIRouter(tags=["operations"])


@router.get("/healthz", response_model=Health, summary="Liveness: the process answers")
async def healthz() -> dict:
    return {"status": "ok"}


@router.get("/readyz", response_model=Readiness, summary="Readiness: the model is loaded and warmed (503 until then)",
            responses={503: {"model": Readiness, "description": "not ready: loading, or failed (with the reason)"}})
async def readyz(engine: Gateway = Depends(get_engine)) -> JSONResponse:
    body = {"ready": engine.ready, "state": engine.state, "error": engine.error,
            "model": engine.identity.as_dict() if engine.identity else None, "load_s": engine.load_s}
    return JSONResponse(body, status_code=200 if engine.ready else 503)


@router.get("/metrics", response_class=Response, summary="Prometheus metrics",
            responses={200: {"content": {"text/plain": {"schema": {"type": "string"}}}}})
async def metrics(m: Metrics = Depends(get_metrics)) -> Response:
    return Response(m.exposition(), media_type=CONTENT_TYPE_LATEST)
