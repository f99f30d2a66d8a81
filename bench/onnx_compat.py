"""Exported policies in an older onnxruntime: the same outputs as today's.

Exports a policy (a tiny fresh run of the base preset, or ``--run``) at the default opset and at
opset 15, then runs each in this environment's onnxruntime and in onnxruntime 1.17 (a throwaway
venv, made with pip unless ``--python`` names one), on the same inputs, and compares every output.
It also records what 1.17 says of a model at IR 10 (what export wrote before it chose the IR version).
Writes bench/results/onnx_compat.json.

    .venv/bin/python bench/onnx_compat.py [--run RUN_DIR] [--python OLD_VENV/bin/python]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

OLD = "onnxruntime==1.17.3"

RUNNER = """
import json, sys
import numpy as np
import onnxruntime as ort
feeds = dict(np.load(sys.argv[2]))
out = {"version": ort.__version__}
try:
    s = ort.InferenceSession(sys.argv[1], providers=["CPUExecutionProvider"])
    names = [o.name for o in s.get_outputs()]
    res = s.run(names, feeds)
    np.savez(sys.argv[3], **dict(zip(names, res)))
    out["ok"] = True
except Exception as e:
    out["ok"] = False
    out["error"] = str(e).splitlines()[0][:300]
print(json.dumps(out))
"""


def _old_python(tmp: Path) -> Path:
    venv = tmp / "old"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
    py = venv / "bin" / "python"
    subprocess.run([str(py), "-m", "pip", "install", "-q", OLD, "numpy<2"], check=True)
    return py


def main() -> int:
    sys.path.insert(0, str(Path(__file__).parent))
    from machine import machine
    from runtime_latency import _train_tiny

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--run", help="a run directory or checkpoint (default: a tiny fresh base run)")
    ap.add_argument("--python", help=f"a Python with {OLD} (default: a throwaway venv)")
    ap.add_argument("--out", default=str(Path(__file__).parent / "results" / "onnx_compat.json"))
    args = ap.parse_args()
    import onnx

    from npc_sdk.export.onnx import export_policy
    from npc_sdk.io import atomic_write_text

    rng = np.random.default_rng(0)
    rows = []
    with tempfile.TemporaryDirectory() as tmp_s:
        tmp = Path(tmp_s)
        run = Path(args.run) if args.run else _train_tiny(tmp)
        old_py = Path(args.python) if args.python else _old_python(tmp)
        models = {}
        for label, opset in (("default", None), ("opset 15", 15)):
            models[label] = Path(export_policy(run, tmp / f"p{opset or 0}.onnx", opset=opset).path)
        ir10 = onnx.load(str(models["default"]))
        ir10.ir_version = 10  # what export wrote before it chose the IR version
        onnx.save(ir10, str(tmp / "ir10.onnx"))
        models["IR 10"] = tmp / "ir10.onnx"
        first = onnx.load(str(models["default"]))
        t = int(next(p.value for p in first.metadata_props if p.key == "frame_stack"))
        f = json.loads(next(p.value for p in first.metadata_props if p.key == "observation"))["linear_size"]
        feeds = {
            "visual": (rng.integers(0, 9, (8, t, 30, 30)) / 8).astype(np.float32),
            "linear": rng.uniform(-1, 1, (8, t * f)).astype(np.float32),
        }
        np.savez(tmp / "feeds.npz", **feeds)
        for label, path in models.items():
            m = onnx.load(str(path))
            opset = next(o.version for o in m.opset_import if o.domain in ("", "ai.onnx"))
            results = {}
            for who, py in (("current", Path(sys.executable)), ("old", old_py)):
                out_npz = tmp / f"{path.stem}-{who}.npz"
                run_ = subprocess.run(
                    [str(py), "-c", RUNNER, str(path), str(tmp / "feeds.npz"), str(out_npz)],
                    capture_output=True,
                    text=True,
                    check=True,
                )
                info = json.loads(run_.stdout.strip().splitlines()[-1])
                if info["ok"]:
                    info["outputs"] = dict(np.load(out_npz))
                results[who] = info
            row = {
                "model": label,
                "opset": int(opset),
                "ir_version": int(m.ir_version),
                "current": results["current"]["version"],
                "old": results["old"]["version"],
                "old_loads": results["old"]["ok"],
            }
            if results["old"]["ok"]:
                a, b = results["current"]["outputs"], results["old"]["outputs"]
                row["max_abs_diff"] = float(max(np.abs(a[k].astype(np.float64) - b[k]).max() for k in a))
                row["same_commands"] = bool(np.array_equal(a["command"], b["command"]))
            else:
                row["old_error"] = results["old"]["error"]
            rows.append(row)
            print(json.dumps(row))
    result = {"command": ".venv/bin/python bench/onnx_compat.py", "machine": machine(1), "rows": rows}
    atomic_write_text(Path(args.out), json.dumps(result, indent=2) + "\n")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
