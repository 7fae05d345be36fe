"""Atomic outputs: a writer killed mid-write leaves the old file or the new one, never a part; and
no module of the package writes an output file except through :mod:`chainscout.core.atomic`."""

from __future__ import annotations

import ast
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from chainscout.core.atomic import (
    atomic_open,
    atomic_path,
    atomic_savefig,
    atomic_write_bytes,
    atomic_write_text,
)

REPO = Path(__file__).resolve().parents[2]
PACKAGE_DIRS = ("core", "planning", "formation", "estimation", "simulation", "benchmarks")
SIZE = 24 * 1024 * 1024  # bytes per version: large enough that a write takes a while

# The child rewrites one file over and over, version k being SIZE bytes all equal to k % 251 + 1,
# through the byte writer or through a library-style write by name into atomic_path.
CHILD = """
import sys, time
from chainscout.core.atomic import atomic_path, atomic_write_bytes
path, how, size = sys.argv[1], sys.argv[2], int(sys.argv[3])
block = 1 << 20
k = 0
while True:
    value = bytes([k % 251 + 1])
    if how == "bytes":
        atomic_write_bytes(path, value * size)
    else:
        with atomic_path(path) as tmp:
            with open(tmp, "wb") as f:
                for _ in range(size // block):
                    f.write(value * block)
    print(k, flush=True)
    k += 1
"""


def _check_whole(path: Path) -> int | None:
    """The version held by ``path`` (None when absent); fails on any partial file."""
    if not path.exists():
        return None
    data = np.fromfile(path, dtype=np.uint8)
    assert data.size == SIZE, f"partial file: {data.size} of {SIZE} bytes"
    assert np.all(data == data[0]), "file mixes two versions"
    return int(data[0])


@pytest.mark.parametrize("how", ["bytes", "path"])
def test_sigkill_during_write_leaves_no_file_or_a_whole_one(tmp_path, how):
    rng = np.random.default_rng(17)
    target = tmp_path / "big.bin"
    seen = set()
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    for trial in range(6):
        proc = subprocess.Popen(
            [sys.executable, "-c", CHILD, str(target), how, str(SIZE)],
            stdout=subprocess.PIPE,
            env=env,
        )
        # the first trial kills the very first write (no file must appear), later ones a
        # rewrite: they wait for one whole write to be reported (however loaded the machine),
        # then kill at a random moment of the next ones
        first = b""
        if trial:
            first = proc.stdout.readline()
            time.sleep(float(rng.uniform(0.0, 0.5)))
        else:
            time.sleep(0.05)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
        versions_done = (first + proc.stdout.read()).split()
        proc.stdout.close()
        v = _check_whole(target)
        if trial == 0:
            assert v is None or versions_done, "a file appeared before any write completed"
        seen.add(v)
    # leftovers of a SIGKILL are hidden temporaries, never the target's name
    assert all(p.name.startswith(".big.") for p in tmp_path.iterdir() if p != target)
    assert seen - {None}, "no write ever completed: the test did not exercise a rewrite"


def test_error_inside_the_block_keeps_the_old_file_and_no_temporary(tmp_path):
    target = tmp_path / "out.json"
    atomic_write_text(target, '{"v": 1}\n')
    with pytest.raises(RuntimeError):
        with atomic_open(target, "w") as f:
            f.write('{"v": 2, "half')
            raise RuntimeError("interrupted")
    assert json.loads(target.read_text()) == {"v": 1}
    with pytest.raises(OSError, match="no file"):
        with atomic_path(tmp_path / "cloud.ply") as tmp:
            assert tmp.suffix == ".ply"  # libraries that pick the format by suffix still can
            tmp.unlink()  # a writer that failed silently
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.json"]


def test_written_files_have_ordinary_permissions_and_content(tmp_path):
    from matplotlib.figure import Figure

    p = atomic_write_bytes(tmp_path / "sub" / "a.bin", b"\x00\x01")
    assert p.read_bytes() == b"\x00\x01"
    mask = os.umask(0)
    os.umask(mask)
    assert p.stat().st_mode & 0o777 == 0o666 & ~mask
    fig = Figure()
    fig.subplots().plot([0, 1], [1, 0])
    png = atomic_savefig(fig, tmp_path / "f.png", dpi=50)
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_cloud_writer_goes_through_a_suffixed_temporary(tmp_path):
    pytest.importorskip("open3d")
    from chainscout.estimation.fusion import write_cloud

    pts = np.random.default_rng(0).uniform(-1, 1, (500, 3))
    for suffix in (".ply", ".pcd"):
        out = write_cloud(pts, tmp_path / f"c{suffix}")
        assert out.stat().st_size > 500 * 3 * 4
    assert sorted(p.name for p in tmp_path.iterdir()) == ["c.pcd", "c.ply"]


# ------------------------------------------------------------------------- the rule, kept by grep

# calls that create or overwrite a file by themselves
WRITER_ATTRS = {
    "write_text",
    "write_bytes",
    "savefig",
    "mimsave",
    "mimwrite",
    "imwrite",
    "write_point_cloud",
    "write_triangle_mesh",
    "to_csv",
    "to_json",
    "tofile",
    "dump",
}
NUMPY_WRITERS = {"save", "savez", "savez_compressed", "savetxt"}
ATOMIC_CONTEXTS = {"atomic_open", "atomic_path"}


def _write_mode(call: ast.Call, mode_index: int) -> bool:
    mode = None
    if len(call.args) > mode_index and isinstance(call.args[mode_index], ast.Constant):
        mode = call.args[mode_index].value
    for kw in call.keywords:
        if kw.arg == "mode" and isinstance(kw.value, ast.Constant):
            mode = kw.value.value
    return isinstance(mode, str) and any(c in mode for c in "wax+")


class _Finder(ast.NodeVisitor):
    def __init__(self):
        self.depth = 0  # nesting of `with atomic_open(...)` / `with atomic_path(...)`
        self.hits: list[tuple[int, str]] = []

    def visit_With(self, node: ast.With) -> None:
        atomic = any(
            isinstance(i.context_expr, ast.Call) and _name(i.context_expr.func) in ATOMIC_CONTEXTS
            for i in node.items
        )
        for item in node.items:
            self.visit(item)
        self.depth += atomic
        for stmt in node.body:
            self.visit(stmt)
        self.depth -= atomic

    def visit_Call(self, node: ast.Call) -> None:
        name = _name(node.func)
        bad = False
        if name in ("open", "fdopen"):
            # open(p, "w"), os.fdopen(fd, "w"), gzip.open(p, "wt") -- but Path(p).open("w")
            by_method = isinstance(node.func, ast.Attribute) and _name(node.func.value) not in (
                "os",
                "io",
                "gzip",
                "bz2",
                "lzma",
                "codecs",
            )
            bad = _write_mode(node, 0 if by_method and name == "open" else 1)
        elif isinstance(node.func, ast.Attribute) and name in WRITER_ATTRS:
            bad = True
        elif isinstance(node.func, ast.Attribute) and name in NUMPY_WRITERS:
            bad = _name(node.func.value) in ("np", "numpy")
        if bad and not self.depth:
            self.hits.append((node.lineno, ast.unparse(node)[:80]))
        self.generic_visit(node)


def _name(func: ast.AST) -> str:
    if isinstance(func, ast.Name):
        return func.id
    if isinstance(func, ast.Attribute):
        return func.attr
    return ""


def _violations(source: str) -> list[tuple[int, str]]:
    finder = _Finder()
    finder.visit(ast.parse(source))
    return finder.hits


def test_the_rule_checker_catches_bare_writes():
    bad = (
        "open(p, 'w').write(s)\n"
        "with open(p, mode='wb') as f: pass\n"
        "Path(p).write_text(s)\n"
        "Path(p).open('a')\n"
        "fig.savefig(p)\n"
        "json.dump(d, f)\n"
        "np.save(p, a)\n"
        "o3d.io.write_point_cloud(p, pc)\n"
        "with atomic_path(p) as t:\n    pass\nfig.savefig(t)\n"
    )
    assert [ln for ln, _ in _violations(bad)] == [1, 2, 3, 4, 5, 6, 7, 8, 11]
    good = (
        "open(p).read()\n"
        "open(p, 'rb')\n"
        "json.dumps(d)\n"
        "with atomic_path(p) as t:\n    o3d.io.write_point_cloud(str(t), pc)\n"
        "with atomic_open(p, 'wb') as f:\n    fig.savefig(f)\n"
    )
    assert _violations(good) == []


def test_no_module_writes_output_files_outside_the_atomic_helper():
    hits = []
    for folder in PACKAGE_DIRS:
        for path in sorted((REPO / folder).rglob("*.py")):
            rel = path.relative_to(REPO)
            if rel == Path("core/atomic.py"):
                continue
            hits += [f"{rel}:{ln}: {code}" for ln, code in _violations(path.read_text())]
    assert not hits, "write through chainscout.core.atomic instead:\n" + "\n".join(hits)
