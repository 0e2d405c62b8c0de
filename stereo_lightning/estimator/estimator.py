"""The project's best estimator behind one call: ``Estimator.load().estimate(left, right)``.

The stereo key-point network finds the receiver's landmarks in both images, triangulates them
through the rig and fits the receiver's template (docs/keypoints.md); with the SGBM + ICP
finish (the default) its pose starts ICP on the pair's sensed cloud and the hybrid's rule
keeps whichever answer it trusts, less ICP's bias fitted on validation. Where the weights carry
them for the finish's resolution, that answer and the key points' own are then averaged per
axis by the inverse of their variances, each σ scaled by its temperature fitted on validation
(tracking.fusion: the two errors are nearly uncorrelated, and where one knows it is lost the
other answers). σ is multiplied by the temperature fitted on validation for the estimator that
answered, so 1σ covers about 68 % of errors.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from stereo_lightning.errors import InputError
from stereo_lightning.estimator.weights import EstimatorWeights, WeightsError
from stereo_lightning.machine.blas_threads import one_blas_thread
from stereo_lightning.tracking.fusion import fuse

FINISHES = ("sgbm-icp", "none")
DEFAULT_FINISH = "sgbm-icp"
SHIPPED_WEIGHTS = Path(__file__).with_name("shipped") / "keypoints-a10-12-20.npz"
PRECISION = "fp32"  # the live network's: at one pair a batch, bf16 gained nothing measured


@dataclass(frozen=True)
class LiveSettings:
    """How the estimator's finish bounds its work per pair (docs/keypoints.md, "Camera
    rate"; scripts/profile_hybrid.py measures each). ``window_margin_m``: SGBM matches only
    the box the start's receiver covers, grown by this much (classical.stereo.window_around):
    at 640 × 360 the whole image at the range's 272 disparities took 132 ms a pair.
    ``refine_points`` and ``refine_iterations``: the trusted start's ICP, on that many
    sensed points for at most that many iterations. ``search_when_flagged``: an untrusted
    start is refined the same way first (from its wider window's cloud, capped as a trusted
    start's), and ICP's own translation search runs only where that fit flags itself; the
    batch hybrid searches every untrusted pair. ``untrusted_margin_factor``: that wider
    window's margin, in window margins (the batch default 3). ``window_max_cells``: a trusted
    window's SGBM work (pixels × disparities) beyond which only every n-th row is matched: a
    receiver at 12 m covers several times the pixels and disparities of one at 20 m. Thinned,
    its cloud often falls under the confident count and the key points answer; four times
    the budget is more accurate and slower (``scripts/compare_live_rules.py --against
    budget4``; docs/keypoints.md, "What the live path costs in accuracy")."""

    window_margin_m: float = 1.0
    refine_points: int = 400
    refine_iterations: int = 10
    search_when_flagged: bool = True
    untrusted_margin_factor: float = 2.0
    window_max_cells: int = 6_000_000


LIVE = LiveSettings()


@dataclass
class Estimator:
    """``estimate(left, right)`` for H×W×3 uint8 RGB images of the card's rig → a dict of
    ``position`` [x, y, z] m, ``attitude_deg`` [roll, pitch, yaw], ``sigma_m`` per axis
    (calibrated), ``path`` (which estimator answered: "learned", "classical",
    "classical-from-learned", "learned-over-icp"), ``averaged`` (that answer was averaged
    with the key points'), ``low_confidence`` (the key points flagged their own fit) and
    ``timings_ms``."""

    learned: object  # inference.pair.KeypointPairPredictor
    hybrid: object | None  # inference.hybrid_pair.HybridPairPredictor, None: no finish
    weights: EstimatorWeights
    card: dict
    finish: str
    average: bool = True  # where the finish's calibration has averaging weights

    @property
    def cascade_from_m(self) -> float | None:
        """The range from which a far receiver gets a second look (``load``'s); None: never."""
        return getattr(self.learned, "from_m", None)

    @classmethod
    def load(
        cls, weights: Path | str | None = None, card: Path | str | dict | None = None,
        finish: str = DEFAULT_FINISH, cascade_from_m: float | None = None, average: bool = True,
    ) -> Estimator:  # fmt: skip
        """``weights``: an estimator weights file (default: the shipped one); ``card``: the
        dataset card (``dataset.json``, or its dict) of the rig the pairs were taken with
        (default: the training set's own rig); ``finish``: one of FINISHES;
        ``cascade_from_m``: a receiver placed beyond this range is looked at again in the
        window around it (inference.cascade; the CLI's default is keypoints.cascade.
        CASCADE_FROM_M), where the card's images are larger than the network's input; None:
        one look; ``average``: the finish's answer averaged with the key points' where the
        weights were calibrated for it (False: the hybrid's answer alone)."""
        from stereo_lightning.dataset import rig_from_card
        from stereo_lightning.dataset.card import rotation_noise_deg
        from stereo_lightning.inference.pair import KeypointPairPredictor
        from stereo_lightning.models.errors import ModelError
        from stereo_lightning.models.registry import load_model

        if finish not in FINISHES:
            raise InputError(f"finish: {finish!r} is not one of {', '.join(FINISHES)}")
        found = EstimatorWeights.load(Path(weights) if weights is not None else SHIPPED_WEIGHTS)
        meta = found.metadata
        card = read_card(card) if card is not None else meta["card"]
        try:
            network = load_model(found.torch_state())
        except ModelError as error:
            raise WeightsError(f"weights: {error}") from None
        rig = rig_from_card(card)
        family = meta.get("family", "a10")
        learned = KeypointPairPredictor(
            network, rig, family, run_network=onnx_runner(network),
            max_attitude_deg=rotation_noise_deg(card),
        )  # fmt: skip
        if cascade_from_m is not None:
            from stereo_lightning.inference.cascade import CascadeKeypointPredictor

            if not cascade_from_m > 0:
                raise InputError(
                    f"cascade: the range it starts from must be positive, not {cascade_from_m}"
                )
            learned = CascadeKeypointPredictor(learned, float(cascade_from_m))
        hybrid = None if finish == "none" else _hybrid(learned, card, family, meta)
        return cls(learned, hybrid, found, card, finish, average)

    def estimate(self, left: np.ndarray, right: np.ndarray, prior=None) -> dict:
        """``prior``: where a tracker expects the receiver, (position, body → world rotation,
        margin m): SGBM starts there beside the network (``estimator.stream``)."""
        began = time.perf_counter()
        with one_blas_thread():
            if self.hybrid is None:
                found = self.learned(left, right)
                found["path"] = "learned"
                learned_ms = 1e3 * (time.perf_counter() - began)
                found["timings_ms"] = {"learned_ms": learned_ms, **found.get("timings_ms", {})}
                temperature = self.weights.metadata.get("keypoint_sigma_temperature")
            else:
                found = self.hybrid(left, right, prior=prior)
                found["low_confidence"] = found["learned_low_confidence"]
                calibration = self.finish_calibration()
                averaging = calibration.get("averaging") if self.average else None
                if averaging:
                    found["position"], found["sigma_m"] = fuse(
                        averaging, found["position"], found["learned_position"],
                        found["sigma_m"], found["learned_sigma_m"],
                    )  # fmt: skip
                    temperature = averaging.get("sigma_temperature")
                else:
                    temperature = calibration.get("sigma_temperature")
                found["averaged"] = bool(averaging)
        found["timings_ms"]["total_ms"] = 1e3 * (time.perf_counter() - began)
        # One factor, or one per axis (evaluation.calibration's coverage-per-axis).
        factor = np.asarray(1.0 if temperature is None else temperature, dtype=float)
        sigma = np.asarray(found["sigma_m"], dtype=float) * factor
        return {
            "position": [float(v) for v in found["position"]],
            "attitude_deg": [float(v) for v in found["attitude_deg"]],
            "sigma_m": [float(v) for v in sigma],
            "sigma_calibrated": temperature is not None,
            "path": found["path"],
            "averaged": bool(found.get("averaged", False)),
            "low_confidence": bool(found.get("low_confidence")),
            "sensed_ahead": bool(found.get("sensed_ahead", False)),
            "sgbm_row_step": int(found.get("sgbm_row_step", 1)),
            "timings_ms": {k: round(float(v), 3) for k, v in found["timings_ms"].items()},
        }

    def finish_calibration(self) -> dict:
        """What was fitted on validation for the hybrid finishing at this card's resolution
        (``sigma_temperature``, ``icp_bias``, and ``averaging``: how the hybrid's answer and
        the key points' are averaged, ``tracking.fusion.fuse``'s, and the average's own
        ``sigma_temperature``): ICP's bias and the
        hybrid's σ differ with the pixels SGBM sees. Empty at a resolution the weights were
        not calibrated at."""
        return finish_calibration(self.weights.metadata, self.card)

    @property
    def model_card(self) -> dict:
        return dict(self.weights.metadata.get("model_card") or {})


def resolution_key(card: dict) -> str:
    from stereo_lightning.dataset import rig_from_card

    rig = rig_from_card(card)
    return f"{rig.width}x{rig.height}"


def finish_calibration(meta: dict, card: dict) -> dict:
    return dict((meta.get("finishes") or {}).get(resolution_key(card)) or {})


def onnx_runner(network):
    """The network in onnxruntime at one thread (8 against torch's 10.5 ms on both images of
    a pair, channels-last, measured by scripts/profile_hybrid.py), exported in memory: the
    other core is SGBM's."""
    import tempfile

    from stereo_lightning.inference.export import export_onnx
    from stereo_lightning.inference.pair import OnnxKeypointRunner

    with tempfile.TemporaryDirectory(prefix="estimator-") as folder:
        model = export_onnx(network, Path(folder) / "keypoints.onnx").read_bytes()
    return OnnxKeypointRunner(model, threads=1)


def _hybrid(learned, card: dict, family: str, meta: dict):
    from stereo_lightning.classical.bias import AxisBias
    from stereo_lightning.classical.cli import estimator_for_rig
    from stereo_lightning.inference.hybrid_pair import HybridPairPredictor
    from stereo_lightning.studio.model_cloud import receiver_cloud

    x_range = ((card.get("config") or {}).get("sampling") or {}).get("x_range_m")
    if not x_range:
        raise InputError("card: config.sampling.x_range_m missing; SGBM's disparity range needs it")
    classical, _ = estimator_for_rig(
        learned.geometry.rig, receiver_cloud(family=family), card, tuple(map(float, x_range)),
        window_margin_m=LIVE.window_margin_m,
    )  # fmt: skip
    classical.refine_points = LIVE.refine_points
    classical.untrusted_margin_factor = LIVE.untrusted_margin_factor
    classical.window_max_cells = LIVE.window_max_cells
    classical.refine_params = replace(classical.refine_params,
                                      max_iterations=LIVE.refine_iterations)  # fmt: skip
    bias = finish_calibration(meta, card).get("icp_bias")
    bias = None if bias is None else AxisBias.from_dict(bias)
    return HybridPairPredictor(learned, classical, meta.get("trust_sigma_m"), bias,
                               search_when_flagged=LIVE.search_when_flagged)  # fmt: skip


def read_card(card: Path | str | dict) -> dict:
    """A dataset card as a dict: given, or read from ``dataset.json`` (or the folder holding
    it); one line naming the file where it is not one."""
    import json

    if isinstance(card, dict):
        return card
    path = Path(card)
    path = path / "dataset.json" if path.is_dir() else path
    try:
        found = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise InputError(f"--card {path}: no such file") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
        raise InputError(f"--card {path}: not a dataset card ({type(error).__name__})") from None
    if not isinstance(found, dict) or "camera" not in found:
        raise InputError(f"--card {path}: not a dataset card (no camera section)")
    return found
