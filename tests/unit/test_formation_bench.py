"""``chainscout bench formation --quick --json`` prints one JSON object with a row per case."""

import json
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]


def test_formation_benchmark_quick_json():
    exe = Path(sys.executable).with_name("chainscout")
    out = subprocess.run(
        [str(exe), "bench", "formation", "--quick", "--json", "--followers", "2"],
        capture_output=True, text=True, timeout=120, cwd=REPO, check=True,
    )  # fmt: skip
    rep = json.loads(out.stdout)
    assert rep["benchmark"] == "formation"
    med = {r["case"]: r["value"] for r in rep["results"] if r["metric"] == "step_ms_median"}
    for name in ("lyapunov", "lqr", "mpc"):
        for model in ("unicycle", "mecanum"):
            assert med[f"{name}/{model}/2-followers"] > 0
    assert any(r["metric"] == "solve_ms_median" for r in rep["results"])
