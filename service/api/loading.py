"""What an engine (service/api/engine.py) and a gateway (service/api/gateway.py) share: the
model's identity, and loading once in the background with a state to report (/readyz)."""

from __future__ import annotations

import threading
from dataclasses import dataclass

from service.api.store import MotionStore, make_store


@dataclass(frozen=True)
class ModelIdentity:
    name: str
    version: str
    fingerprint: str
    body_model: str
    rig: str
    keyframe_fps: float = 0.0

    def as_dict(self) -> dict:
        return {"name": self.name, "version": self.version, "fingerprint": self.fingerprint,
                "body_model": self.body_model, "rig": self.rig, "keyframe_fps": self.keyframe_fps}


class BackgroundLoaded:
    """What an engine and a gateway share: a lazily opened motion store, and a `load()` run once,
    in a background thread by default, with `state` saying where it is. Subclasses set
    `settings`, `state`, `_store`, `_load_lock`, `_thread` and `LOAD_THREAD`, and define `load`."""

    LOAD_THREAD = "imos-load"

    @property
    def store(self) -> MotionStore:
        """The motion store, made on first use (so an app that never serves touches no disk)."""
        if self._store is None:
            self._store = make_store(self.settings)
        return self._store

    @property
    def ready(self) -> bool:
        return self.state == "ready"

    def start(self, background: bool = True) -> None:
        if background:
            self._thread = threading.Thread(target=self.load, name=self.LOAD_THREAD, daemon=True)
            self._thread.start()
        else:
            self.load()

    def wait(self, timeout: float | None = None) -> bool:
        if self._thread is not None:
            self._thread.join(timeout)
        return self.ready

    def load(self) -> None:
        raise NotImplementedError
