"""/metrics for many replicas: any replica answers a scrape with every replica's series.

Behind a load balancer (the Ray Serve proxy) a scrape of /metrics reaches one replica at random;
if each answered with its own counters only, a counter would jump between replicas from one
scrape to the next. So each replica writes its own exposition into a folder every replica shares
(`<IMOS_STORE_DIR>/.metrics/<app>/<replica>.prom`, every FLUSH_S, atomically), and the replica
that is scraped answers with all of them, each sample labelled `replica="<id>"`: the same series
from every replica, at most FLUSH_S old (its own: current). Sum them in the query
(`sum without (replica) (rate(imos_http_requests_total[1m]))`). A replica's file goes when it
stops; a file not rewritten for STALE_S (a replica that died) is left out.

No Ray here: the deployment (service/deploy/ray_serve.py) makes one per replica.
"""

from __future__ import annotations

import logging
import threading
import time
from pathlib import Path

from prometheus_client import CollectorRegistry, generate_latest
from prometheus_client.parser import text_string_to_metric_families
from prometheus_client.samples import Sample

from service.api.metrics import Metrics
from service.files import atomic_write

log = logging.getLogger("service.api")

FLUSH_S = 2.0
STALE_S = 30.0
REPLICA_LABEL = "replica"


def metrics_folder(store_dir: Path, app_name: str) -> Path:
    return Path(store_dir) / ".metrics" / app_name


class _Merged:
    """A collector of parsed families (prometheus_client's custom-collector protocol)."""

    def __init__(self, families: list) -> None:
        self.families = families

    def collect(self):
        return iter(self.families)


def merge_expositions(texts: dict[str, str]) -> bytes:
    """Replica id -> its exposition text; one exposition of all, each sample labelled by replica."""
    families: dict[str, object] = {}
    for replica_id in sorted(texts):
        for family in text_string_to_metric_families(texts[replica_id]):
            samples = [Sample(s.name, {**s.labels, REPLICA_LABEL: replica_id}, s.value, s.timestamp, s.exemplar)
                       for s in family.samples]
            kept = families.setdefault(family.name, family)
            if kept is family:
                family.samples = samples
            else:
                kept.samples.extend(samples)
    registry = CollectorRegistry(auto_describe=False)
    registry.register(_Merged(list(families.values())))
    return generate_latest(registry)


class ClusterMetrics(Metrics):
    """This replica's metrics (the same registry as one server's), written to the shared folder;
    `exposition()` (what /metrics sends) is every live replica's."""

    def __init__(self, folder: Path, replica_id: str) -> None:
        super().__init__()
        self.folder, self.replica_id = Path(folder), replica_id
        self.folder.mkdir(parents=True, exist_ok=True)
        self._path = self.folder / f"{replica_id}.prom"
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def flush(self) -> None:
        atomic_write(self._path, generate_latest(self.registry))

    def start(self) -> None:
        self.flush()
        self._thread = threading.Thread(target=self._flush_loop, name="imos-metrics-flush", daemon=True)
        self._thread.start()

    def _flush_loop(self) -> None:
        while not self._stop.wait(FLUSH_S):
            try:
                self.flush()
            except OSError as e:  # a full disk must not stop the replica
                log.warning("metrics: could not write %s: %s", self._path, e)

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(FLUSH_S + 1)
        self._path.unlink(missing_ok=True)

    def exposition(self) -> bytes:
        texts = {self.replica_id: generate_latest(self.registry).decode()}
        now = time.time()
        for path in self.folder.glob("*.prom"):
            replica_id = path.name[: -len(".prom")]
            if replica_id == self.replica_id:
                continue
            try:
                if now - path.stat().st_mtime <= STALE_S:
                    texts[replica_id] = path.read_text()
            except OSError:  # went while we looked: that replica stopped
                continue
        return merge_expositions(texts)
