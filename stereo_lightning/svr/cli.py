"""`python -m stereo_lightning.svr fit|predict`: bad input is one line on stderr and exit 2."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from stereo_lightning.console import program
from stereo_lightning.dataset.manifest import TEST
from stereo_lightning.errors import InputError, OneLineParser, exit_on_input_error
from stereo_lightning.svr.data import DEFAULT_VIEW, VIEWS
from stereo_lightning.svr.search import Grid, SearchError, SearchSettings

DEFAULT_GRID = Grid()


def _fail(message: str, status: int) -> int:
    print(f"error: {message}", file=sys.stderr)
    return status


def _list_of(kind, allowed=None):
    """A comma-separated option; 'none' stands for None where a value may be absent."""

    def parse(text: str):
        values = []
        for item in text.split(","):
            item = item.strip()
            if item.lower() == "none" and kind is float:
                values.append(None)
                continue
            try:
                value = kind(item)
            except ValueError:
                raise argparse.ArgumentTypeError(f"{item!r} is not a {kind.__name__}") from None
            if allowed is not None and value not in allowed:
                raise argparse.ArgumentTypeError(f"{item!r} is not one of {', '.join(allowed)}")
            values.append(value)
        return tuple(values)

    return parse


def _size(text: str) -> tuple[int, int]:
    try:
        width, height = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not WxH, e.g. 640x360") from None
    if width < 1 or height < 1:
        raise argparse.ArgumentTypeError(f"{text!r}: width and height must be positive")
    return width, height


def _joined(values) -> str:
    return ",".join(
        "none" if v is None else f"{v:g}" if isinstance(v, float) else str(v) for v in values
    )


# The grid's options: flag, Grid field, parser of the comma-separated values, what the help
# says before the default.
GRID_OPTIONS = (
    ("--colours", "colours", _list_of(str, ("gray", "rgb")), ""),
    ("--pca", "pca", _list_of(float), "fractions of variance kept, none = no PCA; "),
    ("--C", "C", _list_of(float), ""),
    ("--kernels", "kernels", _list_of(str, ("rbf", "linear")), ""),
    ("--cells", "cell_sizes", _list_of(int), "HOG cell sizes (px); "),
    ("--bins", "bins", _list_of(int), "HOG orientation bins; "),
    ("--blocks", "blocks", _list_of(int), "HOG cells per block side; "),
    ("--families", "families", _list_of(str, ("svr", "linear")), "model families; "),
)


def build_parser() -> argparse.ArgumentParser:
    # Named when built, not at import: the console names its jobs after importing them.
    parser = OneLineParser(prog=program("python -m stereo_lightning.svr"), description=__doc__)
    jobs = parser.add_subparsers(dest="job", required=True, parser_class=OneLineParser)

    fit = jobs.add_parser("fit", help="search the grid, retrain the winner, test and report")
    fit.add_argument("--data", type=Path, required=True, help="dataset root (datasets/sphere)")
    fit.add_argument("--out", type=Path, required=True, help="new run folder (runs/svr/<name>)")
    fit.add_argument(
        "--view",
        choices=VIEWS,
        default=DEFAULT_VIEW,
        help="image fed to HOG: left (thesis), right, or diff = |L-R|",
    )
    fit.add_argument(
        "--size",
        type=_size,
        default=None,
        help="WxH the images are resized to (default: the card's resolution)",
    )
    for flag, field, kind, what in GRID_OPTIONS:
        default = getattr(DEFAULT_GRID, field)
        fit.add_argument(flag, type=kind, default=default, help=f"{what}default {_joined(default)}")
    fit.add_argument(
        "--overfit-ratio",
        type=float,
        default=10.0,
        help="remove a winner whose holdout RMSE >= this x its train RMSE",
    )
    fit.add_argument("--max-searches", type=int, default=20)
    fit.add_argument("--factor", type=int, default=3, help="halving factor")
    fit.add_argument("--seed", type=int, default=0)
    fit.add_argument("--jobs", type=int, default=2, help="worker processes")

    predict = jobs.add_parser("predict", help="predictions of a saved fit as Parquet")
    predict.add_argument("--model", type=Path, required=True, help="run folder (or its model.json)")
    predict.add_argument("--data", type=Path, required=True)
    predict.add_argument("--split", default=TEST)
    predict.add_argument("--out", type=Path, required=True, help="new .parquet file")
    return parser


@exit_on_input_error
def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    from stereo_lightning.svr.runs import fit, predict

    try:
        if args.job == "fit":
            try:
                settings = SearchSettings(
                    seed=args.seed,
                    n_jobs=args.jobs,
                    overfit_ratio=args.overfit_ratio,
                    max_searches=args.max_searches,
                    factor=args.factor,
                )
                grid = Grid(**{field: getattr(args, flag[2:]) for flag, field, *_ in GRID_OPTIONS})
            except ValueError as error:
                raise InputError(str(error)) from None
            fit(args.data, args.out, grid, view=args.view, size=args.size, settings=settings)
        else:
            predict(args.model, args.data, args.split, args.out)
    except SearchError as error:
        return _fail(str(error), 1)
    return 0
