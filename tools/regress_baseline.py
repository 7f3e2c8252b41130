"""Refresh the committed regression baseline (tests/baselines/regress-s16.json).

    tools/run python tools/regress_baseline.py [--check]

Generates scenes/regress-s16.toml into out/regress/, runs the check of
:mod:`bpfsim.regression` and writes the baseline; with ``--check`` it only
compares and prints the differences (exit 1 if any).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="compare with the baseline instead of writing it")
    ap.add_argument("--out", type=Path, default=ROOT / "out" / "regress")
    a = ap.parse_args(argv)
    from bpfsim import regression
    from bpfsim.generate import generate
    from bpfsim.scene import load_scene
    from bpfsim.seqio import read_sequence

    seq_path = a.out / "regress-s16.mcap"
    a.out.mkdir(parents=True, exist_ok=True)
    generate(load_scene(regression.SCENE), seq_path)
    results = regression.run_check(read_sequence(seq_path), a.out)
    print(json.dumps(results, indent=2))
    if a.check:
        problems = regression.compare(results, regression.load_baseline())
        print("\n".join(problems) or "matches the baseline")
        return 1 if problems else 0
    regression.write_baseline(results)
    print(f"wrote {regression.BASELINE}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
