"""Fit the camera's field of view to the extents the thesis states for its sets (make fit-rig).

    .venv/bin/python scripts/fit_thesis_rig.py [--hfovs 60,65,...] [--pairs 3000]
        [--sequences 1500] [--out reports/thesis-rig]

Plans every thesis set (stereo_lightning/studio/thesis_extents.py) at each candidate
horizontal field of view (16:9, as the thesis's 640×360 renders) with the studio's own sampler,
no rendering, and writes one table of sampled against stated extents (report.md, report.json).
The chosen field is the one whose Y extents are closest to the thesis's over the sets that
state a Y extent the sampler's rules can reach; docs/thesis.md §1 says why Z and the 12–50 m
sequences are left out of the choice.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from stereo_lightning.studio.thesis_extents import THESIS_SETS, scan, score  # noqa: E402

# The sets the choice rests on (docs/thesis.md §1): the pairs' and the 12–20 m sequences' Y.
FIT_SETS = ("pairs-12-20", "pairs-12-50", "sequences-12-20")


def fit_score(rows: list[dict], hfov: float) -> float:
    return score([r for r in rows if r["set"] in FIT_SETS], hfov, terms=("y",))


def span(values) -> str:
    low, high = values
    return f"{low:+.1f} … {high:+.1f}"


def markdown(rows: list[dict], hfovs: list[float], best: float, command: str) -> str:
    stated = {s.key: s for s in THESIS_SETS}
    lines = [
        "# The thesis's camera, fitted to its stated extents",
        "",
        f"`{command}`. Every set planned by the studio's sampler at each horizontal field of "
        "view (16:9); no rendering. Labels are each sequence's last frame; the 12–50 m pairs "
        "are measured beyond 45 m, since the thesis states their extents at maximum distance.",
        "",
        "## Stated by the thesis",
        "",
        "| set | where | Y | Z | X | count |",
        "|---|---|---|---|---|---|",
    ]
    for s in THESIS_SETS:
        y = f"±{s.half_y:g}" if s.half_y else "—"
        z = f"±{s.half_z:g}" if s.half_z else "—"
        x = f"{s.x_range[0]:g}–{s.x_range[1]:g}" if s.x_range else "—"
        lines.append(f"| {s.key} | {s.where} | {y} | {z} | {x} | {s.count or '—'} |")
    lines += [
        "",
        "## Sampled (m), and sampled over stated − 1",
        "",
        "| hfov ° | set | X | Y | Z | sd Y / Z | Y err | Z err | Z centre / stated | count |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for row in rows:
        e, err = row["extents"], row["errors"]

        def pct(key, err=err):
            return f"{100 * err[key]:+.0f} %" if key in err else "—"

        count = f"{e['count']} ({pct('count')})" if stated[row["set"]].count else e["count"]
        lines.append(
            f"| {row['hfov_deg']:g} | {row['set']} | {span(e['x'])} | {span(e['y'])} | "
            f"{span(e['z'])} | {e['sd_y']:.1f} / {e['sd_z']:.1f} | {pct('y')} | {pct('z')} | "
            f"{pct('z_asymmetry')} | {count} |"
        )
    lines += [
        "",
        "## Choice",
        "",
        "RMS of the Y errors over " + ", ".join(FIT_SETS) + ":",
        "",
        "| hfov ° | RMS Y error |",
        "|---|---|",
        *[f"| {h:g} | {100 * fit_score(rows, h):.1f} % |" for h in hfovs],
        "",
        f"Best: **{best:g}°**.",
    ]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--hfovs", default="60,65,68,70,72,75,80,90")
    parser.add_argument("--pairs", type=int, default=3000, help="pairs planned per set")
    parser.add_argument("--sequences", type=int, default=1500, help="sequences per set")
    parser.add_argument("--out", type=Path, default=REPO / "reports" / "thesis-rig")
    args = parser.parse_args(argv)
    try:
        hfovs = [float(h) for h in args.hfovs.split(",") if h]
    except ValueError:
        parser.error(f"--hfovs: expected numbers separated by commas, got {args.hfovs!r}")
    if not hfovs or not all(0 < h < 180 for h in hfovs) or min(args.pairs, args.sequences) < 1:
        parser.error("--hfovs must lie in (0, 180) and --pairs, --sequences be at least 1")
    command = "python scripts/fit_thesis_rig.py " + " ".join(argv or sys.argv[1:])
    rows = scan(hfovs, REPO / "configs" / "render", args.pairs, args.sequences)
    best = min(hfovs, key=lambda h: fit_score(rows, h))
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "report.json").write_text(
        json.dumps({"command": command, "best_hfov_deg": best, "rows": rows}, indent=2) + "\n"
    )
    (args.out / "report.md").write_text(markdown(rows, hfovs, best, command.strip()))
    print(f"best field of view {best:g}°: {args.out / 'report.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
