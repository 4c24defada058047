"""Uploaded objects' ids: the one definition (light: the API's schemas import it)."""

from __future__ import annotations

import re

ID_PREFIX = "obj_"
ID_PATTERN = re.compile(r"obj_[0-9a-f]{24}")  # fullmatch; never a library name (those have no "_")
ID_SCHEMA_PATTERN = r"^obj_[0-9a-f]{24}$"


def is_upload_id(name) -> bool:
    return isinstance(name, str) and ID_PATTERN.fullmatch(name) is not None
