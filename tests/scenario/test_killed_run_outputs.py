"""A `chainscout run` killed (SIGKILL) while it writes its outputs leaves each file whole or absent."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from chainscout.simulation.outputs import read_trajectories

REPO = Path(__file__).resolve().parents[2]
OUTPUTS = ("trajectories.csv", "map.png", "cloud.ply", "animation.gif", "summary.json")


def _check_complete(folder: Path) -> list[str]:
    """Names of the complete outputs in ``folder``; fails on a partial one."""
    present = []
    for name in OUTPUTS:
        p = folder / name
        if not p.exists():
            continue
        data = p.read_bytes()
        if name == "summary.json":
            assert json.loads(data)["scenario"] == "tiny"
        elif name == "trajectories.csv":
            assert data.endswith(b"\n")
            t = read_trajectories(p)
            assert len(t["t"]) > 0 and len(t["t"]) % 4 == 0  # 4 robots per recorded step
        elif name == "map.png":
            assert data.startswith(b"\x89PNG") and data.endswith(b"IEND\xaeB`\x82")
        elif name == "animation.gif":
            assert data.startswith(b"GIF8") and data.endswith(b";")
        elif name == "cloud.ply":
            head, _, body = data.partition(b"end_header\n")
            lines = head.split(b"\n")
            assert b"format binary_little_endian 1.0" in lines
            n = int(next(ln.split()[2] for ln in lines if ln.startswith(b"element vertex")))
            props = [ln for ln in lines if ln.startswith(b"property double")]
            assert n > 0 and len(body) == n * len(props) * 8  # every vertex, nothing cut off
        present.append(name)
    return present


@pytest.mark.slow
def test_killed_run_leaves_whole_outputs_or_none(tmp_path):
    sc = yaml.safe_load((REPO / "scenarios" / "demo.yaml").read_text())
    sc["name"] = "tiny"
    sc["sim"]["max_time"] = 2.0
    sc["output"]["max_frames"] = 10
    scenario = tmp_path / "tiny.yaml"
    scenario.write_text(yaml.safe_dump(sc))
    out = tmp_path / "out"
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    rng = np.random.default_rng(3)
    cmd = [str(REPO / ".venv" / "bin" / "chainscout"), "run", str(scenario), "--out", str(out)]
    for _ in range(2):
        started = time.time()
        proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        try:
            # the outputs are written one after another at the end: kill soon after the first
            # new one appears, in the middle of the rest
            deadline = time.monotonic() + 240
            while not any(
                (out / n).exists() and (out / n).stat().st_mtime >= started for n in OUTPUTS
            ):
                assert proc.poll() is None, proc.stderr.read().decode()
                assert time.monotonic() < deadline, "the run wrote nothing"
                time.sleep(0.005)
            time.sleep(float(rng.uniform(0.0, 0.3)))
        finally:
            proc.send_signal(signal.SIGKILL)
            proc.wait()
            proc.stderr.close()
        present = _check_complete(out)
        assert present, "not even the first output is complete"
        visible = {p.name for p in out.iterdir() if not p.name.startswith(".")}
        assert visible <= set(OUTPUTS)  # leftovers of the kill are hidden temporaries only
