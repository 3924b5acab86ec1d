"""Train the paper's VP regressor (``topview/vp/cnn.py``) on the training sets of the manifest's ``datasets``
section: rendered synthetic frames (``kind: synthetic``) and real clips labelled by the geometric estimators
(``kind: clips``); the paper's own sets are listed there and used where available.

    python pipelines/train_vp.py [--manifest data_manifest.yaml] [--scenes N] [--epochs 100] [--patience 5]
        [--max-minutes M] [--batch 256] [--precision bf16|fp32] [--freeze-blocks 11] [--out topview/vp/weights]
        [--no-real] [--seed 0]

CPU budget: the first ``--freeze-blocks`` trunk blocks keep their ImageNet weights and their outputs are computed
once and cached, so each epoch only runs the later blocks and the heads (the only practical way on 2 cores).
Synthetic frames split 80/10/10 by scene (frames of one scene never straddle splits); real frames train only.
Writes the weights (float16) and their ONNX export, and a model card with the loss curve, the stopping rule that
ended the run and the test-split metrics measured through the shipped inference path.
"""

from __future__ import annotations

import argparse
import json
import time
from multiprocessing import Pool
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
WEATHERS = ("day", "night", "rain")


def _render_scene(seed: int, frames_per_scene: int = 2) -> tuple[np.ndarray, np.ndarray, list[str]]:
    import cv2

    from topview.synth.clip import camera_look
    from topview.synth.render import Renderer
    from topview.synth.scene import make_scene
    from topview.vp.cnn import edges_300

    rng = np.random.default_rng(seed)
    out_e, out_y, weathers = [], [], []
    for k in range(frames_per_scene):
        weather = WEATHERS[int(rng.integers(3))]
        scene = make_scene(100_000 + seed * 7 + k, frames=int(rng.integers(20, 200)), weather=weather)
        renderer = Renderer(scene)
        f = scene.frames - 1
        states = np.stack([a.path.states()[f] for a in scene.agents])
        cam = scene.camera
        img = cv2.resize(renderer.render(states).image_bgr, (cam.width, cam.height), interpolation=cv2.INTER_AREA)
        img = camera_look(img, weather, rng, ("", ""))
        vp = cam.vanishing_point([0, 1, 0]) / [cam.width, cam.height]
        out_e.append(edges_300(img))
        out_y.append(vp)
        weathers.append(weather)
    return np.stack(out_e), np.stack(out_y), weathers


CHUNK_SCENES = 500


def make_dataset(scenes: int, frames_per_scene: int, cache: Path) -> dict:
    """``scenes`` groups (seeds 0..scenes-1) of ``frames_per_scene`` frames, each frame of its own random scene
    (camera, road, traffic, weather), rendered in chunks of 500 groups cached under ``cache``: a larger set
    renders only the chunks it does not have yet. The split keeps a group's frames together."""
    cache.mkdir(parents=True, exist_ok=True)
    parts = []
    for start in range(0, scenes, CHUNK_SCENES):
        stop = min(start + CHUNK_SCENES, scenes)
        path = cache / f"scenes_{start:06d}_{stop:06d}_x{frames_per_scene}.npz"
        if not path.exists():
            t0 = time.time()
            with Pool(2) as pool:
                rendered = pool.starmap(_render_scene, [(s, frames_per_scene) for s in range(start, stop)],
                                        chunksize=16)
            chunk = {"edges": np.concatenate([r[0] for r in rendered]),
                     "vp": np.concatenate([r[1] for r in rendered]),
                     "weather": np.array(sum((r[2] for r in rendered), [])),
                     "scene": np.repeat(np.arange(start, stop), frames_per_scene)}
            partial = path.with_suffix(".partial.npz")
            np.savez(partial, **chunk)
            partial.rename(path)  # an interrupted render never leaves a chunk that looks complete
            print(f"rendered scenes {start}-{stop - 1} ({len(chunk['vp'])} frames) in {time.time() - t0:.0f} s",
                  flush=True)
        with np.load(path, allow_pickle=False) as d:
            parts.append({k: d[k] for k in d.files})
    return {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}


def self_labelled_frames(clips: list[Path], frames_per_clip: int, vp_range: tuple[np.ndarray, np.ndarray],
                         min_confidence: float = 0.4, detector: str = "yolox_nano") -> dict:
    """Real JamCam frames whose labels come from the geometric estimators, not from a person: each clip's road VP
    from ``auto`` on its own tracks and line segments, with no CNN (the network never learns its own guesses).
    A clip whose VP is unsure (confidence below ``min_confidence``) or outside the synthetic labels' range
    ``vp_range`` (normalised min, max) is left out with the reason printed; so is an unreadable clip. Each kept
    frame also goes in mirrored (VP x -> 1 - x): the same street driven on the other side."""
    import cv2

    from topview.camera.view import clip_background
    from topview.detect import make_detector
    from topview.io.video import ClipError, ClipReader
    from topview.pipeline import detect_and_track
    from topview.track import make_tracker
    from topview.vp.auto import estimate_auto
    from topview.vp.cnn import edges_300

    edges, vps, names = [], [], []
    for clip in clips:
        try:
            background = clip_background(clip)
            with ClipReader(clip) as reader:
                tracks, _, _ = detect_and_track(reader, make_detector(detector), make_tracker("bytetrack"))
            h, w = background.shape[:2]
            g = estimate_auto(background, tracks=tracks, cnn=None)
            vp = np.asarray(g.vp, float) / [w, h]
            if g.confidence < min_confidence:
                print(f"  {clip.name}: left out, road VP unsure (auto confidence {g.confidence:.2f})")
                continue
            both = np.array([vp, [1 - vp[0], vp[1]]])  # as seen and mirrored
            if np.any(both < vp_range[0]) or np.any(both > vp_range[1]):
                print(f"  {clip.name}: left out, VP {np.round(vp, 2).tolist()} (normalised) outside the synthetic "
                      f"labels' range")
                continue
            with ClipReader(clip) as reader:
                keep = set(np.linspace(0, reader.info.frame_count - 1, frames_per_clip).round().astype(int))
                frames = [f.image_bgr for f in reader.frames(strict=False) if f.index in keep]
        except ClipError as err:
            print(f"  {clip.name}: left out, {err}")
            continue
        for image in frames:
            edges += [edges_300(image), edges_300(cv2.flip(image, 1))]
            vps += [vp, [1 - vp[0], vp[1]]]
            names += [clip.name, clip.name + " (mirrored)"]
        print(f"  {clip.name}: {len(frames)} frames (x2 mirrored), VP {np.round(g.vp, 1).tolist()} px, "
              f"auto confidence {g.confidence:.2f}")
    if not edges:
        return no_real_frames()
    return {"edges": np.stack(edges), "vp": np.array(vps, float), "source": np.array(names)}


def no_real_frames() -> dict:
    """An empty set of real frames, shaped as :func:`self_labelled_frames` returns them."""
    return {"edges": np.zeros((0, 300, 300), np.uint8), "vp": np.zeros((0, 2)), "source": np.array([], str)}


def main() -> None:
    import torch

    from topview.io.manifest import load_manifest
    from topview.io.models import resolve_model
    from topview.nn.mobilenet_v2 import load_imagenet_features
    from topview.vp.cnn import build_model, export_onnx

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--manifest", type=Path, default=ROOT / "data_manifest.yaml")
    ap.add_argument("--scenes", type=int, default=None,
                    help="synthetic scenes (default: the manifest's synthetic images / frames per scene)")
    ap.add_argument("--frames-per-scene", type=int, default=2)
    ap.add_argument("--no-real", action="store_true", help="synthetic frames only (leave out the clips datasets)")
    ap.add_argument("--epochs", type=int, default=100)
    ap.add_argument("--seed", type=int, default=0,
                    help="the head's initialisation and the training order (the split never changes); another "
                         "seed is another run of the same recipe, to see how much two runs differ")
    ap.add_argument("--patience", type=int, default=5)
    ap.add_argument("--max-minutes", type=float, default=None,
                    help="stop after the epoch that ends past this budget (the card says which rule stopped it)")
    ap.add_argument("--batch", type=int, default=256)
    ap.add_argument("--lr", type=float, default=1e-3)
    ap.add_argument("--precision", choices=("bf16", "fp32"), default="bf16",
                    help="training arithmetic of the trainable blocks (bf16: autocast, 2.8x faster on CPUs "
                         "with AMX, benchmarks/vp_train_precision.py; weights, loss and inference stay float32)")
    ap.add_argument("--blocks", type=int, default=14, help="trunk blocks used (19 = full MobileNetV2)")
    ap.add_argument("--freeze-blocks", type=int, default=11)
    ap.add_argument("--cache", type=Path, default=ROOT / ".cache" / "vp_synth",
                    help="folder of the rendered synthetic frames (chunks of 500 scenes)")
    ap.add_argument("--out", type=Path, default=ROOT / "topview" / "vp" / "weights")
    ap.add_argument("--evaluate-only", action="store_true",
                    help="no training: score the saved weights on the test split and print the metrics")
    ap.add_argument("--test-scenes-from", type=int, default=0,
                    help="with --evaluate-only: only test scenes numbered from N (to compare with a model trained "
                         "on a smaller set, scenes 0..N-1, whose own split may differ)")
    ap.add_argument("--export-onnx", action="store_true",
                    help="no training: export the saved weights for onnxruntime (vp_mobilenet_v2.onnx beside them)")
    args = ap.parse_args()
    if args.export_onnx:
        print(f"exported {export_onnx(args.out / 'vp_mobilenet_v2.pt', args.out / 'vp_mobilenet_v2.onnx')}")
        return
    torch.manual_seed(args.seed)
    torch.set_num_threads(2)
    manifest = load_manifest(args.manifest)
    print("datasets in the manifest:")
    for d in manifest.datasets:
        print(f"  {d.name:20s} {d.kind:9s} {d.images or '':>7} images  "
              f"{'available' if d.available else 'not available here'}")
    synthetic = next((d for d in manifest.datasets if d.kind == "synthetic" and d.available), None)
    scenes = args.scenes or (synthetic.images // args.frames_per_scene if synthetic and synthetic.images else 3000)
    data = make_dataset(scenes, args.frames_per_scene, args.cache)
    rng = np.random.default_rng(0)
    idx = split_by_scene(data["scene"], rng)  # val and test: synthetic scenes only
    test = idx["test"]
    if args.evaluate_only:
        test = test[data["scene"][test] >= args.test_scenes_from]
        print(json.dumps(score_saved(args.out / "vp_mobilenet_v2.pt", data, test), indent=1))
        return

    real = no_real_frames()
    real_sets = [] if args.no_real else [d for d in manifest.datasets if d.kind == "clips" and d.available]
    for d in real_sets:
        folder = manifest.resolve(d.path) if d.path else None
        if folder is None or not folder.is_dir():
            print(f"{d.name}: left out, its folder {folder} does not exist")
            continue
        print(f"{d.name} ({folder}):")
        more = self_labelled_frames(sorted(folder.glob("*.mp4")), d.frames_per_clip or 24,
                                    (data["vp"].min(0), data["vp"].max(0)))
        real = {k: np.concatenate([real[k], more[k]]) for k in real}
    n_synth = len(data["vp"])
    train_rows = np.concatenate([idx["train"], n_synth + np.arange(len(real["vp"]))])  # real frames: train only
    model = build_model(args.blocks)
    weights, _ = resolve_model("mobilenet_v2_imagenet", models=manifest.models)
    model.trunk.load_state_dict(load_imagenet_features(weights, args.blocks).state_dict())
    feats = frozen_features(model, np.concatenate([data["edges"], real["edges"]]), args.freeze_blocks,
                            cache=args.cache.parent / "vp_features")
    target = torch.from_numpy(np.concatenate([data["vp"], real["vp"]])).float()
    args.out.mkdir(parents=True, exist_ok=True)
    pt = args.out / "vp_mobilenet_v2.pt"

    def save(state_dict):
        state = {k: (v.half() if v.is_floating_point() else v).contiguous() for k, v in state_dict.items()}
        state["_num_blocks"] = torch.tensor(args.blocks)
        torch.save(state, pt)

    max_seconds = None if args.max_minutes is None else 60 * args.max_minutes
    history, best, best_state = fit(model, feats, target, {**idx, "train": train_rows}, args.freeze_blocks,
                                    args.epochs, args.patience, args.batch, args.lr,
                                    rng if args.seed == 0 else np.random.default_rng(args.seed),  # 0: as shipped
                                    on_best=save,
                                    bf16=args.precision == "bf16", max_seconds=max_seconds)  # interrupted: best kept
    save(best_state)
    export_onnx(pt, args.out / "vp_mobilenet_v2.onnx")
    real_clips = sorted({s.removesuffix(" (mirrored)") for s in real["source"]})
    card = {"data": {"synthetic": f"{n_synth} frames, each of its own random scene (topview.synth: camera, road, "
                                  f"traffic, day/night/rain), split in {scenes} groups of {args.frames_per_scene}",
                     "real": f"{len(real['vp'])} frames ({len(real['vp']) // 2} and their mirror images) of "
                             f"{len(real_clips)} JamCam clips, labelled by auto (tracks + lines), not by hand",
                     "real_clips": real_clips,
                     "split": "synthetic 80/10/10 by scene; the real frames are train only (evaluation on "
                              "real footage uses other cameras: pipelines/evaluate_vp.py)",
                     "train_frames": int(len(train_rows)), "val_frames": int(len(idx["val"])),
                     "test_frames": int(len(test))},
            "input": "grey 300x300 Canny edges", "trunk_blocks": args.blocks, "frozen_blocks": args.freeze_blocks,
            "precision": args.precision, "batch": args.batch, "lr": args.lr, "seed": args.seed,
            "epochs_run": len(history),
            "stopped": stop_reason(history, args.patience, args.epochs), "best_val_logcosh": best,
            **score_saved(pt, data, test), "history": history,
            "paper_mse": {"day": 0.038, "night": 0.045, "adverse_weather": 0.060}}
    write_model_card(args.out, card)
    print(json.dumps({k: v for k, v in card.items() if k != "history"}, indent=1))


def write_model_card(out: Path, card: dict) -> None:
    """The card three ways: ``model_card.json`` (everything), ``model_card.md`` (for people) and
    ``loss_curve.png``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    (out / "model_card.json").write_text(json.dumps(card, indent=1))
    hist = card["history"]
    fig, ax = plt.subplots(figsize=(6, 3.5), dpi=100)
    ax.semilogy([h["epoch"] for h in hist], [h["train_logcosh"] for h in hist], label="train (dropout on)")
    ax.semilogy([h["epoch"] for h in hist], [h["val_logcosh"] for h in hist], label="validation")
    ax.set_xlabel("epoch")
    ax.set_ylabel("log-cosh loss")
    ax.legend()
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(out / "loss_curve.png")
    plt.close(fig)
    data, by_weather = card["data"], card["test_normalised_mse_by_weather"]
    paper = card["paper_mse"]
    lines = [
        "# VP regressor (the paper's MobileNetV2 model): model card", "",
        "Written by `pipelines/train_vp.py`; every figure below is from that run (`model_card.json` has them all).",
        "", "## Data",
        f"- Synthetic: {data['synthetic']}.", f"- Real: {data['real']}: {', '.join(data['real_clips']) or 'none'}.",
        f"- Split: {data['split']}. Frames: {data['train_frames']} train, {data['val_frames']} validation, "
        f"{data['test_frames']} test.", "",
        "## Training",
        f"- Input {card['input']}; the first {card['trunk_blocks']} MobileNetV2 blocks from ImageNet, the first "
        f"{card['frozen_blocks']} frozen; two heads of FC 100 - ReLU - dropout 0.5 (x2) - linear.",
        f"- Log-cosh loss, Adam (lr {card['lr']}), batch {card['batch']}, {card['precision']} on the trainable "
        f"blocks; {card['epochs_run']} epochs, stopped by {card['stopped']}.", "",
        "![loss curve](loss_curve.png)", "",
        "## Synthetic test split (through onnxruntime, float32)", "",
        "| | normalised MSE | the paper's |", "|---|---|---|",
        f"| day | {by_weather['day']:.5f} | {paper['day']} |",
        f"| night | {by_weather['night']:.5f} | {paper['night']} |",
        f"| rain | {by_weather['rain']:.5f} | {paper['adverse_weather']} (adverse weather) |",
        f"| all | {card['test_normalised_mse']:.5f} | |", "",
        f"Median angle at the image's bottom centre: {card['test_median_angle_deg_at_bottom_centre']:.2f} deg. "
        "The paper's figures are on its own street-view and CCTV sets, not comparable frame for frame.", "",
        "## Limits",
        "- The real frames' labels are the geometric estimators' output, not a person's: the network learns "
        "their errors too.",
        "- Synthetic scenes are simpler than real streets; on real footage (York Urban, BrnoCompSpeed, labelled "
        "JamCam clips: `pipelines/evaluate_vp.py`) the line and track estimators are far more accurate, and "
        "`auto` only turns to the CNN when they have no evidence.",
    ]
    (out / "model_card.md").write_text("\n".join(lines) + "\n")


def stop_reason(history: list[dict], patience: int, epochs: int) -> str:
    best_epoch = int(np.argmin([h["val_logcosh"] for h in history])) + 1
    if len(history) - best_epoch >= patience:
        return f"early stopping: {patience} epochs without a better validation loss after epoch {best_epoch}"
    if len(history) >= epochs:
        return f"the epoch limit ({epochs})"
    return f"the time budget, {len(history) - best_epoch} epochs after the best (epoch {best_epoch})"


def score_saved(weights: Path, data: dict, test: np.ndarray) -> dict:
    """Test-split metrics of the saved weights through the shipped inference path (onnxruntime, float32)."""
    from topview.vp.cnn import CnnVP

    model = CnnVP(weights, threads=2)
    pred = np.concatenate([model.predict_normalised(data["edges"][test[s:s + 64]]) for s in range(0, len(test), 64)])
    return {"inference_backend": model.backend, **test_metrics(pred, data["vp"][test], data["weather"][test])}


def split_by_scene(scene: np.ndarray, rng: np.random.Generator) -> dict[str, np.ndarray]:
    """Frame indices of an 80/10/10 train / val / test split by scene: frames of one scene never straddle splits."""
    scenes = np.unique(scene)
    rng.shuffle(scenes)
    n_tr, n_va = int(0.8 * len(scenes)), int(0.1 * len(scenes))
    split = {"train": scenes[:n_tr], "val": scenes[n_tr:n_tr + n_va], "test": scenes[n_tr + n_va:]}
    return {k: np.flatnonzero(np.isin(scene, v)) for k, v in split.items()}


def frozen_features(model, edges: np.ndarray, freeze_blocks: int, cache: Path | None = None):
    """The frozen trunk blocks' output for every frame, computed once (float16): each epoch then only runs the
    later blocks and the heads. With ``cache`` (a folder) they are kept there, keyed by the frames' and the frozen
    weights' bytes, so a second run on the same frames (another seed, an ablation) skips the 20 minutes that
    20,000 frames take on 2 cores."""
    import hashlib

    import torch

    key = None
    if cache is not None:
        digest = hashlib.sha256(np.ascontiguousarray(edges).data)
        for tensor in model.trunk[:freeze_blocks].state_dict().values():
            digest.update(tensor.detach().cpu().numpy().tobytes())
        key = cache / f"features_{freeze_blocks}_{digest.hexdigest()[:24]}.npy"
        if key.exists():
            feats = torch.from_numpy(np.load(key))
            print(f"frozen features {tuple(feats.shape)} read from {key}")
            return feats
    model.eval()
    t0 = time.time()
    with torch.no_grad():
        feats = torch.cat([model.trunk[:freeze_blocks](model.normalise(torch.from_numpy(edges[s:s + 128]))).half()
                           for s in range(0, len(edges), 128)])
    print(f"computed frozen features {tuple(feats.shape)} in {time.time() - t0:.0f} s")
    if key is not None:
        cache.mkdir(parents=True, exist_ok=True)
        partial = key.with_suffix(".partial.npy")
        np.save(partial, feats.numpy())
        partial.rename(key)  # never a half-written file under the final name
    return feats


def predict(model, feats, rows: np.ndarray, freeze_blocks: int) -> np.ndarray:
    import torch

    model.eval()
    with torch.no_grad():
        i = torch.from_numpy(rows)
        return torch.cat([model(feats[i[s:s + 512]].float(), start=freeze_blocks)
                          for s in range(0, len(i), 512)]).numpy()


def train_step(model, opt, feats, target, freeze_blocks: int, bf16: bool, layout) -> float:
    """One Adam step on a batch of frozen-block features in memory ``layout`` (the model's own), the trainable
    blocks under bfloat16 autocast with ``bf16``, the loss in float32. Returns the batch's log-cosh loss."""
    import torch

    from topview.vp.cnn import log_cosh

    with torch.autocast("cpu", dtype=torch.bfloat16, enabled=bf16):
        out = model(feats.float().contiguous(memory_format=layout), start=freeze_blocks)
    loss = log_cosh(out.float(), target)
    opt.zero_grad()
    loss.backward()
    opt.step()
    return float(loss.detach())


def fit(model, feats, target, idx: dict, freeze_blocks: int, epochs: int, patience: int, batch: int, lr: float,
        rng: np.random.Generator, on_best=None, bf16: bool = False, max_seconds: float | None = None
        ) -> tuple[list[dict], float, dict]:
    """Adam on the log-cosh loss, early stopping after ``patience`` epochs without a better validation loss:
    (history, best validation loss, best state dict). ``on_best(state_dict)`` is called at each new best.

    ``bf16``: the trainable blocks run under bfloat16 autocast in channels-last layout (on this machine's AMX
    CPU 11.5 against 31.8 ms a frame in float32: ``benchmarks/vp_train_precision.py``); weights, optimiser and
    loss stay float32. ``max_seconds``: no new epoch starts once the training has run this long."""
    import torch

    from topview.vp.cnn import log_cosh

    layout = torch.channels_last if bf16 else torch.contiguous_format
    model.to(memory_format=layout)
    for p in model.trunk[:freeze_blocks].parameters():
        p.requires_grad = False
    opt = torch.optim.Adam([p for p in model.parameters() if p.requires_grad], lr=lr)
    history, best, best_state, bad, t_start = [], np.inf, None, 0, time.time()
    for epoch in range(epochs):
        model.train()
        for m in model.trunk[:freeze_blocks].modules():
            m.eval()
        perm = torch.from_numpy(rng.permutation(idx["train"]))
        t_ep, total = time.time(), 0.0
        for s in range(0, len(perm), batch):
            b = perm[s:s + batch]
            total += train_step(model, opt, feats[b], target[b], freeze_blocks, bf16, layout) * len(b)
        val = float(log_cosh(torch.from_numpy(predict(model, feats, idx["val"], freeze_blocks)),
                             target[torch.from_numpy(idx["val"])]))
        history.append({"epoch": epoch + 1, "train_logcosh": total / len(perm), "val_logcosh": val,
                        "seconds": time.time() - t_ep})
        print(json.dumps(history[-1]), flush=True)
        if val < best - 1e-6:
            best, bad = val, 0
            best_state = {k: v.detach().clone() for k, v in model.state_dict().items()}
            if on_best is not None:
                on_best(best_state)
        else:
            bad += 1
            if bad >= patience:
                break
        if max_seconds is not None and time.time() - t_start > max_seconds:
            break
    model.to(memory_format=torch.contiguous_format)
    return history, best, best_state


def test_metrics(pred: np.ndarray, truth: np.ndarray, weather: np.ndarray) -> dict:
    from topview.vp.auto import ray_angle_deg

    angles = [ray_angle_deg(p * [352, 288], t * [352, 288], 352, 288) for p, t in zip(pred, truth)]
    return {"test_normalised_mse": float(np.mean((pred - truth) ** 2)),
            "test_normalised_mse_by_weather": {w: float(np.mean((pred[weather == w] - truth[weather == w]) ** 2))
                                               for w in WEATHERS},
            "test_median_angle_deg_at_bottom_centre": float(np.median(angles)), "test_frames": int(len(pred))}


if __name__ == "__main__":
    main()
