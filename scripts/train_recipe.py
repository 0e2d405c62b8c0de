"""``make train-cnn`` and ``make train-rnn``: fit a training recipe on a rendered dataset.

    .venv/bin/python scripts/train_recipe.py train-cnn --recipe yolo --named-by ARCH \
        --data datasets/x [--config path.yaml] [--cnn-checkpoint c.ckpt] [-- fit arguments]

Both are checked before the fit starts, because LightningCLI's refusal of a missing recipe or
an empty data folder comes after seconds of imports and names neither the Make variable nor
the fix: each is one line on stderr and exit 2. The fit is printed, then run as it is.
"""

from __future__ import annotations

import argparse
import shlex
import subprocess
import sys
from pathlib import Path

EXIT_INPUT = 2
RECIPES = Path("configs/train/model")


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("target", help="the make target, for the messages")
    p.add_argument("--recipe", required=True, help=f"a recipe's name in {RECIPES}/")
    p.add_argument("--named-by", required=True, help="the make variable that names the recipe")
    p.add_argument("--config", help="a recipe file, in place of --recipe")
    p.add_argument("--data", type=Path, required=True, help="the dataset folder to fit on")
    p.add_argument("--cnn-checkpoint", help="the CNN a CNN-LSTM starts from")
    return p


def refusal(target: str, config: Path, named_by: str, data: Path) -> str | None:
    """What stops the fit before it starts, as one line; None when nothing does."""
    if not config.is_file():
        return (f"{target}: no {config}; {named_by} names a recipe in {RECIPES}/ "
                "(or pass CONFIG=path)")  # fmt: skip
    if not (data / "dataset.json").is_file():
        return f"{target}: {data} holds no dataset; render it first (make render DATASET=…)"
    return None


def fit_command(
    config: Path, data: Path, cnn_checkpoint: str | None, extra: list[str]
) -> list[str]:
    command = [sys.executable, "-m", "stereo_lightning", "fit", "--config", str(config)]
    command += ["--data.init_args.root", str(data)]
    if cnn_checkpoint:
        command += ["--model.init_args.cnn_checkpoint", cnn_checkpoint]
    return [*command, *extra]


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    split = argv.index("--") if "--" in argv else len(argv)
    args = parser().parse_args(argv[:split])
    config = Path(args.config or RECIPES / f"{args.recipe}.yaml")
    problem = refusal(args.target, config, args.named_by, args.data)
    if problem:
        print(problem, file=sys.stderr)
        return EXIT_INPUT
    command = fit_command(config, args.data, args.cnn_checkpoint, argv[split + 1 :])
    print("+ " + shlex.join(command), file=sys.stderr, flush=True)
    return subprocess.call(command)


if __name__ == "__main__":
    sys.exit(main())
