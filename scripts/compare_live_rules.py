"""The live estimator under two rules for its untrusted starts, alternated pair by pair.

    .venv/bin/python scripts/compare_live_rules.py --data DIR [--split val] [--pairs 495]
        [--against batch|margin3|budget4] [--weights W.npz]

This machine type's speed drifts by a third within minutes, so two rules timed in two runs are
not comparable; here both answer every pair in one process, in alternating order, and each
rule's p95 and p99 (ms) and RMSE and median (cm) are printed side by side. ``batch``: every
untrusted start searched in a window of three margins, with BLAS's own threads (the batch
hybrid's rule, and the live path before ``estimator.LiveSettings.search_when_flagged``);
``margin3``: the untrusted window at three window margins instead of LiveSettings' two;
``budget4``: four times LiveSettings' ``window_max_cells``, so a near receiver's window is
matched on more of its rows. The live estimator is the other rule. Run it on an otherwise
idle machine.
"""

from __future__ import annotations

import argparse
import contextlib
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from stereo_lightning.dataset import Dataset  # noqa: E402

WARMUP = 5


def rules(estimator, against: str) -> dict:
    """name → a function that sets the estimator to that rule."""
    import stereo_lightning.estimator.estimator as live

    blas, hybrid = live.one_blas_thread, estimator.hybrid
    margin = hybrid.estimator.untrusted_margin_factor
    budget = hybrid.estimator.window_max_cells

    def set_rule(search_when_flagged, one_thread, factor, cells=budget):
        def apply():
            hybrid.search_when_flagged = search_when_flagged
            live.one_blas_thread = blas if one_thread else contextlib.nullcontext
            hybrid.estimator.untrusted_margin_factor = factor
            hybrid.estimator.window_max_cells = cells

        return apply

    # batch: the live path before LiveSettings' untrusted rule (every untrusted start searched
    # in a window of three margins, BLAS's own threads); margin3: the live rule in that window;
    # budget4: the live rule with four times the trusted window's row budget.
    other = {
        "batch": set_rule(False, False, 3.0),
        "margin3": set_rule(True, True, 3.0),
        "budget4": set_rule(True, True, margin, 4 * budget),
    }[against]
    return {"live": set_rule(True, True, margin), against: other}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--data", type=Path, required=True)
    parser.add_argument("--split", default="val")
    parser.add_argument("--pairs", type=int, default=495)
    parser.add_argument("--against", choices=("batch", "margin3", "budget4"), default="batch")
    parser.add_argument("--weights", type=Path, help="estimator weights (default: the shipped)")
    args = parser.parse_args(argv)
    from stereo_lightning.estimator import Estimator
    from stereo_lightning.estimator.cli import dataset_rgb

    data = Dataset(args.data)
    estimator = Estimator.load(args.weights, data.card(), "sgbm-icp")
    columns = ["split", "left_path", "right_path", "x", "y", "z"]
    rows = [r for r in data.manifest(columns).to_pylist() if r["split"] == args.split]
    rows = rows[: args.pairs + WARMUP]
    chosen = rules(estimator, args.against)
    found = {name: ([], []) for name in chosen}
    for i, row in enumerate(rows):
        left, right = dataset_rgb(data, row["left_path"]), dataset_rgb(data, row["right_path"])
        for name in list(chosen)[:: 1 if i % 2 else -1]:  # alternating which goes first
            chosen[name]()
            began = time.perf_counter()
            answer = estimator.estimate(left, right)
            elapsed = 1e3 * (time.perf_counter() - began)
            if i >= WARMUP:
                truth = np.array([row["x"], row["y"], row["z"]])
                found[name][0].append(elapsed)
                found[name][1].append(np.linalg.norm(np.asarray(answer["position"]) - truth))
    chosen["live"]()
    if not rows[WARMUP:]:
        print(f"error: --data {args.data}: fewer than {WARMUP + 1} {args.split} pairs",
              file=sys.stderr)  # fmt: skip
        return 2
    print(f"{args.data.name} {args.split}, {len(rows) - WARMUP} pairs, alternated:")
    for name, (ms, errors) in found.items():
        errors = np.asarray(errors)
        print(f"  {name:8s} median {np.median(ms):5.1f} ms, p95 {np.percentile(ms, 95):6.1f}, "
              f"p99 {np.percentile(ms, 99):6.1f}; RMSE {100 * np.sqrt(np.mean(errors**2)):.2f} "
              f"cm, median {100 * np.median(errors):.2f}")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
