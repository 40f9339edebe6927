"""`make bench`: run every bench/*_bench.py, print its figures, collect them in results.json.

Each bench module has `run() -> dict`; figures are measured, printed and stored, never asserted
(these machines are noisy). One failing bench is reported and does not hide the others.
"""

import importlib
import json
import os
import platform
import sys
import time
import traceback
from pathlib import Path

import tqdm

# Before any bench imports mujoco: headless EGL rendering (as `make bench` and the tests set it).
os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("PYOPENGL_PLATFORM", "egl")

HERE = Path(__file__).resolve().parent


def machine() -> dict:
    info = {"platform": platform.platform(), "python": platform.python_version(),
            "cpus": os.cpu_count(), "processor": platform.processor()}
    try:
        import torch
        info["torch"] = torch.__version__
        info["cuda"] = torch.cuda.get_device_name(0) if torch.cuda.is_available() else None
    except ImportError:
        pass
    return info


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    names = sorted(p.stem for p in HERE.glob("*_bench.py"))
    if argv:
        unknown = [a for a in argv if not any(a in n for n in names)]
        if unknown:  # a typo must not replace the last full run's results.json with nothing
            print(f"no bench matches {', '.join(unknown)}; benches: {', '.join(names)}", file=sys.stderr)
            return 2
        names = [n for n in names if any(a in n for a in argv)]
    results = {"machine": machine(), "started": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "benches": {}}
    failed = []
    for name in tqdm.tqdm(names, desc="benches", unit="bench"):
        print(f"\n=== {name} ===", flush=True)
        t0 = time.perf_counter()
        try:
            figures = importlib.import_module(f"bench.{name}").run()
            results["benches"][name] = {"figures": figures, "wall_s": time.perf_counter() - t0}
        except Exception as exc:  # report and go on: one broken bench must not hide the rest
            traceback.print_exc()
            results["benches"][name] = {"error": repr(exc)}
            failed.append(name)
    out = HERE / "results.json"
    out.write_text(json.dumps(results, indent=2, default=float))
    print(f"\nwrote {out}" + (f"; FAILED: {', '.join(failed)}" if failed else ""))
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
