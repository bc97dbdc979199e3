"""tools/check_module_sizes.py: modules over the limit fail the lint step; generated stubs and caches do not count."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SCRIPT = ROOT / "tools" / "check_module_sizes.py"


def run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(SCRIPT), *args], capture_output=True, text=True, timeout=60)


def test_modules_over_the_limit_are_listed_longest_first_and_fail(tmp_path):
    (tmp_path / "pkg").mkdir()
    (tmp_path / "pkg" / "long.py").write_text("x = 1\n" * 12)
    (tmp_path / "longer.py").write_text("x = 1\n" * 15)
    (tmp_path / "short.py").write_text("x = 1\n" * 10)
    r = run("--max-lines", "10", str(tmp_path))
    assert r.returncode == 1
    lines = r.stdout.splitlines()
    assert [line.split(":")[0].rsplit("/", 1)[-1] for line in lines] == ["longer.py", "long.py"]
    assert "15 lines (limit 10)" in lines[0]
    assert "2 module(s) over 10 lines" in r.stderr


def test_generated_stubs_caches_and_other_files_are_not_counted(tmp_path):
    for name in ("api_pb2.py", "api_pb2_grpc.py", ".venv/lib/big.py", "__pycache__/big.py", "notes.txt"):
        (tmp_path / name).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / name).write_text("x = 1\n" * 50)
    r = run("--max-lines", "10", str(tmp_path))
    assert r.returncode == 0, r.stdout + r.stderr
    assert "at most 10 lines" in r.stdout


def test_a_missing_path_is_an_error_not_a_pass(tmp_path):
    r = run(str(tmp_path / "nowhere"))
    assert r.returncode == 1 and "no such file or directory" in r.stderr
