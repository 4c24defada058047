"""The requests the synthesiser cannot serve: each error's message says what is accepted
(service/api/engine.py turns them into 4xx answers)."""

from __future__ import annotations

from service.vocabulary import nearest


class RequestError(ValueError):
    """A request the synthesiser cannot serve; the message says what is accepted."""


class UnknownNameError(RequestError):
    def __init__(self, kind: str, name: str, choices: tuple[str, ...] | list[str], extra: str = "") -> None:
        self.kind, self.name = kind, name
        self.nearest = nearest(str(name), tuple(choices))
        self.accepted = list(choices)
        super().__init__(f"unknown {kind} {name!r}; nearest valid: {', '.join(self.nearest)}{extra}")


class UnknownIntentError(UnknownNameError):
    def __init__(self, name: str, choices, extra: str = "") -> None:
        super().__init__("intent", name, choices, extra)


class UnknownObjectError(UnknownNameError):
    def __init__(self, name: str, choices, extra: str = "") -> None:
        super().__init__("object", name, choices, extra)


class UnreachableError(RequestError):
    pass


class UnknownUploadError(UnknownObjectError):
    """An upload id (service.objects.ids) with no uploaded object behind it (never uploaded, or evicted)."""

    @classmethod
    def missing(cls, name: str, choices) -> UnknownUploadError:
        return cls(name, tuple(choices), extra="; no uploaded object has this id (upload it with POST /v1/objects; "
                   "uploads are evicted when the store is full)")
