"""Peak memory of ``gapflyt detect`` on a rendered scan (default 3840×2160, N = 4).

The scan is rendered by ``gapflyt scene`` in one process; the detection runs
in a fresh one (``detect`` as the CLI runs it: files read, TS²P, outputs
encoded), which reports its traced peak (tracemalloc: NumPy and Python
allocations) and its peak resident set (``ru_maxrss``: everything, OpenCV
included). The reference is the size of the decoded input (N + 1 RGB
frames); the figure is given as a ratio to it and in MB.

Usage::

    python benchmarks/detect_memory.py --width 3840 --height 2160 --n-frames 4 \
        --json benchmarks/results/detect_memory_4k.json
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

CHILD = r"""
import json, resource, sys, time, tracemalloc
from pathlib import Path
from gapflyt._shared.imagefiles import read_image
from gapflyt.perception.detect import detect_gap
folder, flow = Path(sys.argv[1]), sys.argv[2]
meta = json.loads((folder / "scene.json").read_text())
ref = meta["reference_index"]
base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
tracemalloc.start()
t0 = time.perf_counter()
images = [read_image(folder / name) for name in meta["frames"]]
from gapflyt.perception.detect import detection_preset
from dataclasses import replace
params = replace(detection_preset("default"), flow=flow)
det = detect_gap(images[ref], [im for i, im in enumerate(images) if i != ref], params)
seconds = time.perf_counter() - t0
print(json.dumps({"traced_peak_mb": tracemalloc.get_traced_memory()[1] / 1e6,
                  "maxrss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e3,
                  "maxrss_before_mb": base / 1e3, "found": bool(det.found), "area_px": int(det.area_px),
                  "seconds": seconds, "input_mb": sum(im.nbytes for im in images) / 1e6}))
"""


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--width", type=int, default=3840)
    parser.add_argument("--height", type=int, default=2160)
    parser.add_argument("--n-frames", type=int, default=4)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--flow", default="dis-medium")
    parser.add_argument("--bound-ratio", type=float, default=20.0,
                        help="Fail (exit 1) when the peak RSS exceeds this many times the decoded input.")
    parser.add_argument("--json", type=Path, default=None)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        scene = Path(tmp) / "scene"
        subprocess.run([sys.executable, "-c", "from gapflyt.cli.app import main; main()", "scene", "--seed",
                        str(args.seed), "--width", str(args.width), "--height", str(args.height), "--n-frames",
                        str(args.n_frames), "--out", str(scene)], check=True, capture_output=True)
        out = subprocess.run([sys.executable, "-c", CHILD, str(scene), args.flow], check=True,
                             capture_output=True, text=True)
    from gapflyt._shared.jsonio import write_json
    from gapflyt.bench.record import machine_record

    result = json.loads(out.stdout.strip().splitlines()[-1])
    result.update({"width": args.width, "height": args.height, "n_frames": args.n_frames, "seed": args.seed,
                   "flow": args.flow, "rss_per_input": result["maxrss_mb"] / result["input_mb"],
                   "traced_per_input": result["traced_peak_mb"] / result["input_mb"],
                   "bound_ratio": args.bound_ratio, "machine": machine_record(),
                   "command": " ".join(["python benchmarks/detect_memory.py", *sys.argv[1:]])})
    print(json.dumps({k: v for k, v in result.items() if k != "machine"}, indent=1))
    if args.json:
        write_json(args.json, result)
    if result["rss_per_input"] > args.bound_ratio:
        sys.exit(f"peak RSS {result['maxrss_mb']:.0f} MB is {result['rss_per_input']:.1f}× the input, "
                 f"over the bound {args.bound_ratio:g}×")


if __name__ == "__main__":
    main()
