"""Learning curve of `make train`'s default: accuracy error against episodes and wall-clock s.

Runs the training program with its default configuration (override with key=value arguments,
e.g. ``python -m bench.learning_curve train.episodes=10000``) into ``bench/out/learning_curve``
and leaves there ``metrics.csv`` (the curve as CSV) and ``learning_curve.png``. The baseline
printed beside it is the untrained policy's error (the first evaluation row).
"""

from __future__ import annotations

import csv
import shutil
import sys
import time
from pathlib import Path

from hydra import compose, initialize_config_dir

from agents import train

OUT = Path(__file__).resolve().parent / "out" / "learning_curve"


def main(argv: list[str] | None = None) -> None:
    overrides = list(sys.argv[1:] if argv is None else argv)
    overrides += ["eval.enabled=false", "record.enabled=false", "train.progress=false",
                  "train.snapshot_fractions=[]"]
    with initialize_config_dir(config_dir=str(train.CONF_DIR), version_base="1.3"):
        cfg = compose("config", overrides=overrides)
    if OUT.exists():
        shutil.rmtree(OUT)
    t0 = time.perf_counter()
    train.train(cfg, OUT)
    wall = time.perf_counter() - t0
    rows = list(csv.DictReader(open(OUT / "metrics.csv")))
    print(f"learning curve ({len(rows)} evaluations, {wall:.0f} s wall) -> {OUT}/metrics.csv, "
          f"{OUT}/learning_curve.png")
    print(f"{'episodes':>9} {'wall s':>8} {'accuracy error (deg)':>21}")
    for r in rows:
        print(f"{int(r['episodes']):9d} {float(r['wall_s']):8.1f} "
              f"{float(r['accuracy_error_deg']):21.3f}")
    first, last = float(rows[0]["accuracy_error_deg"]), float(rows[-1]["accuracy_error_deg"])
    print(f"final / first evaluation: {last:.3f} / {first:.3f} deg = {last / first:.3f} "
          f"(paper after 300,000 episodes: 0.64 deg)")


if __name__ == "__main__":
    main()
