"""Which reading of the thesis's "RMSE" its own SVR figures allow (make thesis-reading).

    .venv/bin/python scripts/thesis_reading.py [--out reports/thesis-reading] [--bench-out F]

The thesis's SVR row gives a test RMSE of 1.145 m with R² 0.9754 on the sphere set, and says
its largest errors were in y. With the per-axis variances of this project's own sphere plan
(configs/render/sphere.yaml, planned, not rendered), the R² bounds the summed per-axis MSE;
each reading of the RMSE (stereo_lightning.evaluation.thesis_reading) implies its own. A
reading outside the bound cannot have produced both figures. The same test is run on this
project's own SVR figures (computed as Euclidean RMSE), which it must accept.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from stereo_lightning.evaluation.thesis_reading import (  # noqa: E402
    AXES,
    READINGS,
    consistent,
    r2_range_m2,
    reading_range_m2,
)

THESIS_SVR = {"rmse_m": 1.145, "r2": 0.9754, "largest_axis": "y"}  # thesis §2.3
SPHERE_CONFIG = REPO / "configs" / "render" / "sphere.yaml"
OWN_SVR_RECORDS = ("svr_sphere_test_rmse_m", "svr_sphere_test_r2")  # make train-svr's


def sphere_variances() -> list[float]:
    from stereo_lightning.studio.config import load_config
    from stereo_lightning.studio.plan import build_plan

    plan = build_plan(load_config(SPHERE_CONFIG))
    return [float(np.var(plan.column(axis).to_numpy())) for axis in AXES]


def verdicts(rmse_m: float, r2: float, variances, largest_axis: str | None) -> dict:
    allowed = r2_range_m2(r2, variances)
    narrowed = r2_range_m2(r2, variances, largest_axis) if largest_axis else allowed
    return {
        "rmse_m": rmse_m,
        "r2": r2,
        "allowed_summed_mse_m2": list(allowed),
        "allowed_summed_mse_largest_axis_m2": list(narrowed),
        "readings": {
            reading: {"summed_mse_m2": list(reading_range_m2(rmse_m, reading)),
                      "consistent": consistent(rmse_m, reading, narrowed)}
            for reading in READINGS
        },
    }  # fmt: skip


def own_svr(bench: Path) -> dict | None:
    if not bench.is_file():
        return None
    records = {r["name"]: r for r in json.loads(bench.read_text())}
    if not all(name in records for name in OWN_SVR_RECORDS):
        return None
    rmse, r2 = (records[name]["value"] for name in OWN_SVR_RECORDS)
    return {"rmse_m": rmse, "r2": r2, "machine": records[OWN_SVR_RECORDS[0]].get("machine")}


def markdown(result: dict) -> str:
    variances = ", ".join(f"{a} {v:.1f}" for a, v in zip(AXES, result["variances_m2"], strict=True))
    thesis = result["thesis_svr"]
    low, high = thesis["allowed_summed_mse_m2"]
    narrow_low, narrow_high = thesis["allowed_summed_mse_largest_axis_m2"]
    lines = [
        "# The thesis's RMSE: which reading its SVR figures allow",
        "",
        f"Sphere plan `{SPHERE_CONFIG.relative_to(REPO)}`, per-axis variances (m²): {variances}. "
        f"The thesis's R² {thesis['r2']} (scikit-learn's uniform average over the axes) allows a "
        f"summed per-axis MSE of {low:.2f}–{high:.2f} m², and {narrow_low:.2f}–{narrow_high:.2f} "
        "m² with its largest errors in y (thesis §2.3). Written by "
        "`scripts/thesis_reading.py` (`make thesis-reading`).",
        "",
        "| RMSE read as | summed MSE it means (m²) | consistent with the R² |",
        "|---|---|---|",
    ]
    for reading, row in thesis["readings"].items():
        s_low, s_high = row["summed_mse_m2"]
        span = f"{s_low:.2f}" if s_low == s_high else f"{s_low:.2f}–{s_high:.2f}"
        lines.append(f"| {reading.replace('_', ' ')} | {span} | "
                     f"{'yes' if row['consistent'] else '**no**'} |")  # fmt: skip
    own = result.get("own_svr")
    if own:
        verdict = "accepts" if own["readings"]["euclidean"]["consistent"] else "**rejects**"
        lines += [
            "",
            f"Check of the method: this project's own SVR ({100 * own['rmse_m']:.1f} cm "
            f"Euclidean, R² {own['r2']:.4f}, benchmarks.json) — the test {verdict} the "
            "reading it was computed with.",
        ]
    favoured = [r for r, row in thesis["readings"].items() if row["consistent"]]
    lines += ["", f"Readings the thesis's figures allow: {', '.join(favoured) or 'none'}."]
    return "\n".join(lines) + "\n"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=REPO / "reports" / "thesis-reading")
    parser.add_argument("--bench-out", type=Path, help="merge the verdicts into this")
    args = parser.parse_args()
    variances = sphere_variances()
    result = {
        "variances_m2": variances,
        "thesis_svr": verdicts(
            THESIS_SVR["rmse_m"], THESIS_SVR["r2"], variances, THESIS_SVR["largest_axis"]
        ),
    }
    own = own_svr(REPO / "benchmarks.json")
    if own:
        result["own_svr"] = {**own, **verdicts(own["rmse_m"], own["r2"], variances, None)}
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "report.json").write_text(json.dumps(result, indent=2) + "\n")
    (args.out / "report.md").write_text(markdown(result))
    if args.bench_out:
        from stereo_lightning.machine.benchrecord import emit, record

        command = "make thesis-reading"
        thesis = result["thesis_svr"]
        low, high = thesis["allowed_summed_mse_largest_axis_m2"]
        records = [
            record("thesis_reading_svr_allowed_summed_mse_low_m2", low, "m2", command),
            record("thesis_reading_svr_allowed_summed_mse_high_m2", high, "m2", command),
        ]
        records += [record(f"thesis_reading_svr_{reading}_consistent", float(row["consistent"]),
                           "bool", command)
                    for reading, row in thesis["readings"].items()]  # fmt: skip
        emit(records, args.bench_out)
    print(f"[thesis-reading] report: {args.out / 'report.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
