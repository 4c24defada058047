"""IMoS service: the runtime (API, ONNX runner, object optimizer, body model, exporters)."""

__version__ = "0.1.0"
