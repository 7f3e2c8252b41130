"""Refresh the committed regression baseline (tests/baselines/regress-s16.json), or check against it.

    tools/run python tools/regress_baseline.py [--check] [--threads N] [--broken NAME]

Generates the check's scenes (``scenes/regress-s16.toml``, ``scenes/regress-combo-s16.toml``)
into ``out/regress/``, trains the check's activity models, runs the check of
:mod:`bpfsim.regression` (every run group over its seeds, and the rule check) and writes the
baseline; with ``--check`` it only compares and prints the differences (exit 1 if any).
``--threads`` limits the BLAS/OpenMP threads (rerun with another count to see a second
machine's worth of floating-point noise); ``--broken`` runs the check on one deliberately
broken variant of the HMM method (:data:`bpfsim.regression.BROKEN`), which must fail.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="compare with the baseline instead of writing it")
    ap.add_argument("--out", type=Path, default=ROOT / "out" / "regress")
    ap.add_argument("--threads", type=int, default=None, help="BLAS/OpenMP threads (default: the library's)")
    ap.add_argument("--broken", default=None, help="check a broken variant of the HMM method (implies --check)")
    ap.add_argument("--no-runs", action="store_true", help="only the rule check (with --check)")
    ap.add_argument("--note", default="", help="why the baseline moved (stored in the JSON)")
    a = ap.parse_args(argv)
    if a.threads is not None:
        for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
            os.environ[var] = str(a.threads)
    from bpfsim import regression
    from bpfsim.generate import generate
    from bpfsim.scene import load_scene
    from bpfsim.seqio import read_sequence

    a.out.mkdir(parents=True, exist_ok=True)
    seqs = {}
    for name, scene in regression.SCENES.items():
        path = a.out / f"{scene.stem}.mcap"
        if not path.exists():
            generate(load_scene(scene), path)
        seqs[name] = read_sequence(path)
    models = regression.train_check_models(a.out)
    check = a.check or a.broken is not None
    ctx = regression.broken_variant(a.broken) if a.broken else contextlib.nullcontext()
    t0 = time.perf_counter()
    with ctx:
        groups = () if a.no_runs else None
        results = regression.run_check(seqs, a.out / "runs", models=models, groups=groups)
    print(json.dumps(results["runs"], indent=1))
    print(f"[regress] {time.perf_counter() - t0:.1f} s, threads {a.threads or 'default'}", file=sys.stderr)
    if check:
        problems = regression.compare(results, regression.load_baseline())
        print("\n".join(problems) or "matches the baseline")
        return 1 if problems else 0
    regression.write_baseline(results, note=a.note)
    print(f"wrote {regression.BASELINE}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
