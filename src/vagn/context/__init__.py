"""The context predictor: networks (V, VG), training on segment labels (Eq. 2), export to
TorchScript and ONNX with metadata, and per-step prediction. The robot-side predictor lives in
`vagn.runtime`."""

from vagn.context.core import TrainResult, predict, train

__all__ = ["TrainResult", "predict", "train"]
