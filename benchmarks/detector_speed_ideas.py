"""Can YOLOX-Nano run faster on these CPUs without a new model? Two ideas, built from the catalogued model file in
a temporary folder (nothing is written beside the models), timed against it:

- int8: onnxruntime's static quantisation (QDQ, per-channel int8 weights, uint8 activations), calibrated on every
  25th frame of the unlabelled JamCam clips (``../shared/data/jamcam_clips``; the labelled clips are left for AP),
  after the opset is raised to 13 for per-channel scales. These CPUs have VNNI, which int8 convolutions use.
- batched: the export's batch of 1 made a free dimension (its three Reshapes take the batch as 0, "copy", instead
  of 1), so that 8 frames go through in one call, as the pipeline batches them.

Each variant runs at 2 intra-op threads (``--threads``) on letterboxed JamCam frames, rounds interleaved; its output is compared
with the model's (max abs difference of the raw head). AP is not measured: neither idea is fast enough to need it.

    python benchmarks/detector_speed_ideas.py [--rounds 7] [--threads 2]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd

from topview.detect.onnx_detector import _letterbox
from topview.io.manifest import load_manifest
from topview.io.models import resolve_model
from topview.io.video import ClipReader

ROOT = Path(__file__).resolve().parent.parent
CLIPS = ROOT.parent / "shared/data/jamcam_clips"
INPUT = 416


def jamcam_inputs(every: int = 25) -> np.ndarray:
    """Every ``every``-th frame of the unlabelled clips, letterboxed as the detector feeds YOLOX (N, 3, 416, 416)."""
    out = []
    for clip in sorted(CLIPS.glob("*.mp4")):
        with ClipReader(clip) as reader:
            for frame in reader.frames(strict=False, stride=every):
                canvas, _ = _letterbox(frame.image_bgr, (INPUT, INPUT), centred=False)
                out.append(canvas.astype(np.float32).transpose(2, 0, 1))
    if not out:
        raise SystemExit(f"no clips under {CLIPS}")
    return np.stack(out)


def int8_model(src: Path, out: Path, calibration: np.ndarray) -> Path:
    import onnx
    from onnx import version_converter
    from onnxruntime.quantization import CalibrationDataReader, QuantFormat, QuantType, quantize_static
    from onnxruntime.quantization.shape_inference import quant_pre_process

    class Frames(CalibrationDataReader):
        def __init__(self):
            self.frames = iter(calibration)

        def get_next(self):
            x = next(self.frames, None)
            return None if x is None else {"images": x[None]}

    opset13, pre = out / "opset13.onnx", out / "pre.onnx"
    onnx.save(version_converter.convert_version(onnx.load(str(src)), 13), str(opset13))
    quant_pre_process(str(opset13), str(pre))
    quantize_static(str(pre), str(out / "int8.onnx"), Frames(), quant_format=QuantFormat.QDQ, per_channel=True,
                    activation_type=QuantType.QUInt8, weight_type=QuantType.QInt8)
    return out / "int8.onnx"


def batched_model(src: Path, out: Path) -> Path:
    import onnx
    from onnx import numpy_helper

    model = onnx.load(str(src))
    graph = model.graph
    tensors = {t.name: t for t in graph.initializer}
    tensors.update({n.output[0]: n.attribute[0].t for n in graph.node if n.op_type == "Constant"})
    for node in graph.node:
        if node.op_type == "Reshape":
            shape = tensors[node.input[1]]
            value = numpy_helper.to_array(shape).copy()
            value[0] = 0  # the input's own batch
            shape.CopyFrom(numpy_helper.from_array(value.astype(np.int64), shape.name))
    graph.input[0].type.tensor_type.shape.dim[0].dim_param = "n"
    graph.output[0].type.tensor_type.shape.dim[0].dim_param = "n"
    del graph.value_info[:]
    onnx.save(model, str(out / "batched.onnx"))
    return out / "batched.onnx"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--rounds", type=int, default=7)
    ap.add_argument("--threads", type=int, default=2, help="intra-op threads (a nightly worker of two: 1)")
    args = ap.parse_args()
    import onnxruntime as ort

    src, _ = resolve_model("yolox_nano", load_manifest(ROOT / "data_manifest.yaml").models, allow_download=False)
    frames = jamcam_inputs()
    batch = frames[:8]
    options = ort.SessionOptions()
    options.intra_op_num_threads, options.inter_op_num_threads = args.threads, 1
    with tempfile.TemporaryDirectory() as tmp:
        paths = {"fp32 (the model)": src, "int8 static, per-channel": int8_model(src, Path(tmp), frames),
                 "batched": batched_model(src, Path(tmp))}
        sessions = {k: ort.InferenceSession(str(p), options, providers=["CPUExecutionProvider"])
                    for k, p in paths.items()}

        def one_by_one(session):
            return np.concatenate([session.run(None, {"images": batch[i:i + 1]})[0] for i in range(len(batch))])

        runs = {"fp32 (the model), one frame a call": lambda: one_by_one(sessions["fp32 (the model)"]),
                "int8, one frame a call": lambda: one_by_one(sessions["int8 static, per-channel"]),
                "batched, 8 frames a call": lambda: sessions["batched"].run(None, {"images": batch})[0]}
        reference = runs["fp32 (the model), one frame a call"]()
        diff = {k: float(np.abs(f() - reference).max()) for k, f in runs.items()}
        times = {k: [] for k in runs}
        for _ in range(args.rounds):  # interleaved, so the machine's drift falls on every variant alike
            for k, f in runs.items():
                t0 = time.perf_counter()
                f()
                times[k].append((time.perf_counter() - t0) / len(batch) * 1000)
    base = np.median(times["fp32 (the model), one frame a call"])
    table = pd.DataFrame({"ms_per_frame": {k: np.median(v) for k, v in times.items()},
                          "vs_model": {k: np.median(v) / base for k, v in times.items()},
                          "max_abs_diff_raw_output": diff})
    print(f"YOLOX-Nano 416, {len(batch)} JamCam frames, {args.threads} threads, median of {args.rounds} interleaved rounds; "
          f"int8 calibrated on {len(frames)} frames of {CLIPS.name}")
    print(table.round(3).to_string())


if __name__ == "__main__":
    main()
