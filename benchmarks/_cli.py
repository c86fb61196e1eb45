"""What the benchmarks' command lines share."""

from __future__ import annotations

import argparse
import json


def parser(module: str, doc: str | None) -> argparse.ArgumentParser:
    """The argument parser of ``python -m <module>``, described by the first line of
    ``doc`` (the module's docstring)."""
    return argparse.ArgumentParser(
        prog=f"python -m {module}", description=(doc or "").split("\n")[0]
    )


def write_json(result: dict, path: str | None, indent: int = 1) -> None:
    """Write ``result`` as JSON to the file ``path``; nothing without a path (None or "")."""
    if path:
        with open(path, "w") as f:
            json.dump(result, f, indent=indent)
