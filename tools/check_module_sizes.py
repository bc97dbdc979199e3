"""Fail when a Python module is too long to read in one go.

    python tools/check_module_sizes.py [--max-lines 400] [PATH ...]

Counts the lines of every `*.py` file under the given paths (default: service/ clients/ benchmarks/ tools/ of
the checkout), leaving out the generated protobuf/gRPC stubs (`*_pb2.py`, `*_pb2_grpc.py`) and hidden, cache and
build directories. Prints each module over the limit, longest first, and exits 1 if there is any; 0 otherwise.
`./dev.sh lint` runs it.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Iterable, Iterator
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
DEFAULT_PATHS = ("service", "clients", "benchmarks", "tools")
MAX_LINES = 400
SKIP_DIRS = {"__pycache__", "build", "dist", "node_modules"}


def is_generated(path: Path) -> bool:
    return path.name.endswith(("_pb2.py", "_pb2_grpc.py"))


def _skipped_dir(part: str) -> bool:
    return part.startswith(".") or part in SKIP_DIRS or part.endswith(".egg-info")


def modules(paths: Iterable[Path]) -> Iterator[Path]:
    """The non-generated `*.py` files under `paths` (files are taken as given), sorted, without duplicates."""
    found: set[Path] = set()
    for path in paths:
        if path.is_file():
            candidates: Iterable[Path] = [path]
        elif path.is_dir():
            candidates = (p for p in path.rglob("*.py") if not any(_skipped_dir(d) for d in p.relative_to(path).parts))
        else:
            raise SystemExit(f"check_module_sizes: no such file or directory: {path}")
        found.update(p for p in candidates if p.suffix == ".py" and not is_generated(p))
    yield from sorted(found)


def line_count(path: Path) -> int:
    with path.open("rb") as f:
        return sum(1 for _ in f)


def too_long(paths: Iterable[Path], max_lines: int = MAX_LINES) -> list[tuple[Path, int]]:
    """(module, lines) of every module over `max_lines`, longest first."""
    sizes = [(p, line_count(p)) for p in modules(paths)]
    return sorted(((p, n) for p, n in sizes if n > max_lines), key=lambda pn: (-pn[1], str(pn[0])))


def _shown(path: Path) -> str:
    try:
        return str(path.resolve().relative_to(ROOT))
    except ValueError:
        return str(path)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("paths", nargs="*", type=Path, help=f"files or directories (default: {' '.join(DEFAULT_PATHS)})")
    ap.add_argument("--max-lines", type=int, default=MAX_LINES, help=f"the limit (default {MAX_LINES})")
    args = ap.parse_args(argv)
    paths = args.paths or [ROOT / p for p in DEFAULT_PATHS]
    over = too_long(paths, args.max_lines)
    if not over:
        print(f"module sizes: every module is at most {args.max_lines} lines")
        return 0
    for path, n in over:
        print(f"{_shown(path)}: {n} lines (limit {args.max_lines})")
    print(
        f"module sizes: {len(over)} module(s) over {args.max_lines} lines; split each into modules that read on "
        "their own (generated *_pb2*.py stubs are not counted)",
        file=sys.stderr,
    )
    return 1


if __name__ == "__main__":
    sys.exit(main())
