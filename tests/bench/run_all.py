"""Run every benchmark (tests/bench/bench_*.py main()) and collect their JSON in bench-out/."""

from __future__ import annotations

import importlib.util
import json
import sys
import time
from pathlib import Path

HERE = Path(__file__).parent
ROOT = HERE.parents[1]


def main(names: list[str]) -> int:
    sys.path.insert(0, str(ROOT))
    out = ROOT / "bench-out"
    out.mkdir(exist_ok=True)
    results: dict[str, object] = {}
    for path in sorted(HERE.glob("bench_*.py")):
        topic = path.stem.removeprefix("bench_")
        if names and topic not in names:
            continue
        spec = importlib.util.spec_from_file_location(path.stem, path)
        assert spec is not None and spec.loader is not None
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        print(f"\n=== {topic} ===", flush=True)
        t0 = time.perf_counter()
        results[topic] = module.main()
        print(f"({topic}: {time.perf_counter() - t0:.1f} s)", flush=True)
    (out / "all.json").write_text(json.dumps(results, indent=2, default=str) + "\n")
    print(f"\nJSON in {out}/")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
