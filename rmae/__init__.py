"""RMAE: the intersensory autoencoder and its algorithms on plain arrays (no zenoh, no MuJoCo).

Public API (physical units rad, N, mm, N·m at every function; network units stay inside):
``RmaeModel`` (weights + metadata, to_bytes/from_bytes, save/load), ``train_initial``,
``OnlineLearner``, ``Controller``, ``Estimator`` (+ ``estimate_plain/_a/_a_prime``),
``AnomalyDetector``, ``PullTest``/``run_pull_test``/``reinit_length``, ``predict``/``encode``/
``decode``/``muscle_jacobian``, the parameter dataclasses and the named errors.

Training needs torch; it is imported on first use of ``train_initial``/``TrainReport`` so that the
services that only run the network (controller, estimator, detector, verifier) never load it.
"""

from typing import Any

from rmae.controller import Controller, ControlResult
from rmae.detector import AnomalyDetector, Detection
from rmae.errors import (
    RmaeChecksumError,
    RmaeError,
    RmaeFormatError,
    RmaeInputError,
    RmaeModelError,
    RmaeRobotMismatchError,
)
from rmae.estimator import Estimator, estimate_a, estimate_a_prime, estimate_plain
from rmae.infer import Prediction, decode, encode, muscle_jacobian, predict
from rmae.model import RmaeModel
from rmae.online import ObserveResult, OnlineLearner
from rmae.params import (
    ControlParams,
    DetectParams,
    EstimateParams,
    InitParams,
    OnlineParams,
    PartWeights,
    VerifyParams,
    ZSearchParams,
)
from rmae.threads import blas_threads, single_threaded
from rmae.verifier import (
    PlantLike,
    PullTest,
    Verdict,
    VerifyStep,
    reinit_length,
    run_pull_test,
    verification_order,
)

__all__ = [
    "AnomalyDetector",
    "ControlParams",
    "ControlResult",
    "Controller",
    "DetectParams",
    "Detection",
    "EstimateParams",
    "Estimator",
    "InitParams",
    "ObserveResult",
    "OnlineLearner",
    "OnlineParams",
    "PartWeights",
    "PlantLike",
    "Prediction",
    "PullTest",
    "RmaeChecksumError",
    "RmaeError",
    "RmaeFormatError",
    "RmaeInputError",
    "RmaeModel",
    "RmaeModelError",
    "RmaeRobotMismatchError",
    "TrainReport",
    "Verdict",
    "VerifyParams",
    "VerifyStep",
    "ZSearchParams",
    "blas_threads",
    "single_threaded",
    "decode",
    "encode",
    "estimate_a",
    "estimate_a_prime",
    "estimate_plain",
    "muscle_jacobian",
    "predict",
    "reinit_length",
    "verification_order",
    "run_pull_test",
    "train_initial",
]


def __getattr__(name: str) -> Any:
    if name in ("train_initial", "TrainReport"):
        from rmae import training

        return getattr(training, name)
    raise AttributeError(f"module 'rmae' has no attribute {name!r}")
