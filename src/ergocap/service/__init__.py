"""The live service over HTTP: the running service, its settings, metrics, app and dashboard.

``ergocap serve`` = :func:`create_app` (FastAPI, dashboard, WebSocket) over
:class:`LiveService` (a source → :meth:`ergocap.pipeline.Pipeline.live` → warnings,
recorder, dashboard push). :func:`run_offline` runs a recording through the same
service without HTTP (``kinematics --live``, ``assess --live``).
"""

from .app import DASHBOARD_DIR, create_app
from .live_service import LiveService, open_source
from .metrics import LatencyHistogram
from .offline import OfflineRun, run_offline
from .settings import ServiceSettings

__all__ = ["create_app", "DASHBOARD_DIR", "LiveService", "open_source", "LatencyHistogram", "OfflineRun",
           "run_offline", "ServiceSettings"]
