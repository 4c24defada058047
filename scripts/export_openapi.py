#!/usr/bin/env python3
"""Write openapi.yaml (the top-level OpenAPI document) from the app; --check compares instead.

    python scripts/export_openapi.py          # regenerate openapi.yaml
    python scripts/export_openapi.py --check  # exit 1 if openapi.yaml differs from the app

tests/test_openapi.py fails when the file and the app differ.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from service.api.commands import add_openapi_arguments, run_openapi  # noqa: E402

if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_openapi_arguments(parser)
    sys.exit(run_openapi(parser.parse_args()))
