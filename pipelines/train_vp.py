"""Train the paper's VP regressor (``topview/vp/cnn.py``) on synthetic frames, driven by the manifest's
``datasets`` section.

    python pipelines/train_vp.py [--manifest data_manifest.yaml] [--scenes 3000] [--frames-per-scene 2]
        [--epochs 100] [--patience 5] [--batch 256] [--freeze-blocks 7] [--out topview/vp/weights]

CPU budget: the first ``--freeze-blocks`` trunk blocks keep their ImageNet weights and their outputs are computed
once and cached, so each epoch only runs the later blocks and the heads (the only practical way on 2 cores).
Split 80/10/10 by scene (frames of one scene never straddle splits). Writes the weights (float16), a model card
with the loss curve and the test-split metrics.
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


def make_dataset(scenes: int, frames_per_scene: int, cache: Path) -> dict:
    if cache.exists():
        d = np.load(cache, allow_pickle=False)
        if len(d["scene"]) == scenes * frames_per_scene:
            return {k: d[k] for k in d.files}
    t0 = time.time()
    with Pool(2) as pool:
        parts = pool.starmap(_render_scene, [(s, frames_per_scene) for s in range(scenes)], chunksize=16)
    data = {"edges": np.concatenate([p[0] for p in parts]), "vp": np.concatenate([p[1] for p in parts]),
            "weather": np.array(sum((p[2] for p in parts), [])),
            "scene": np.repeat(np.arange(scenes), frames_per_scene)}
    cache.parent.mkdir(parents=True, exist_ok=True)
    np.savez(cache, **data)
    print(f"rendered {len(data['vp'])} frames from {scenes} scenes in {time.time() - t0:.0f} s")
    return data


def main() -> None:
    import torch

    from topview.io.manifest import load_manifest
    from topview.io.models import resolve_model
    from topview.nn.mobilenet_v2 import load_imagenet_features
    from topview.vp.cnn import build_model, export_onnx

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--manifest", type=Path, default=ROOT / "data_manifest.yaml")
    ap.add_argument("--scenes", type=int, default=3000)
    ap.add_argument("--frames-per-scene", type=int, default=2)
    ap.add_argument("--epochs", type=int, default=100)
    ap.add_argument("--patience", type=int, default=5)
    ap.add_argument("--batch", type=int, default=256)
    ap.add_argument("--lr", type=float, default=1e-3)
    ap.add_argument("--blocks", type=int, default=14, help="trunk blocks used (19 = full MobileNetV2)")
    ap.add_argument("--freeze-blocks", type=int, default=11)
    ap.add_argument("--cache", type=Path, default=ROOT / ".cache" / "vp_synth.npz")
    ap.add_argument("--out", type=Path, default=ROOT / "topview" / "vp" / "weights")
    ap.add_argument("--evaluate-only", action="store_true",
                    help="no training: score the saved weights on the test split and (re)write the model card")
    ap.add_argument("--export-onnx", action="store_true",
                    help="no training: export the saved weights for onnxruntime (vp_mobilenet_v2.onnx beside them)")
    ap.add_argument("--history-log", type=Path, default=None,
                    help="with --evaluate-only: a training log whose JSON lines give the loss history")
    args = ap.parse_args()
    if args.export_onnx:
        print(f"exported {export_onnx(args.out / 'vp_mobilenet_v2.pt', args.out / 'vp_mobilenet_v2.onnx')}")
        return
    torch.manual_seed(0)
    torch.set_num_threads(2)
    manifest = load_manifest(args.manifest)
    listed = [d for d in manifest.datasets]
    print("datasets in the manifest:")
    for d in listed:
        print(f"  {d.name:20s} {d.images or '':>7} images  {'available' if d.available else 'not available here'}")
    data = make_dataset(args.scenes, args.frames_per_scene, args.cache)
    rng = np.random.default_rng(0)
    idx = split_by_scene(data["scene"], rng)
    scenes = np.unique(data["scene"])

    if args.evaluate_only:
        return evaluate_saved(args, data, idx, len(scenes))
    model = build_model(args.blocks)
    weights, _ = resolve_model("mobilenet_v2_imagenet", models=manifest.models)
    model.trunk.load_state_dict(load_imagenet_features(weights, args.blocks).state_dict())
    feats = frozen_features(model, data["edges"], args.freeze_blocks)
    target = torch.from_numpy(data["vp"]).float()
    args.out.mkdir(parents=True, exist_ok=True)

    def save(state_dict):
        state = {k: v.half() if v.is_floating_point() else v for k, v in state_dict.items()}
        state["_num_blocks"] = torch.tensor(args.blocks)
        torch.save(state, args.out / "vp_mobilenet_v2.pt")

    history, best, best_state = fit(model, feats, target, idx, args.freeze_blocks, args.epochs, args.patience,
                                    args.batch, args.lr, rng, on_best=save)  # an interrupted run keeps its best
    model.load_state_dict(best_state)
    pred = predict(model, feats, idx["test"], args.freeze_blocks)
    metrics = test_metrics(pred, data["vp"][idx["test"]], data["weather"][idx["test"]])
    save(best_state)
    export_onnx(args.out / "vp_mobilenet_v2.pt", args.out / "vp_mobilenet_v2.onnx")
    card = {"data": f"{len(data['vp'])} synthetic frames from {len(scenes)} scenes (topview.synth), "
                    f"day/night/rain; split 80/10/10 by scene",
            "input": "grey 300x300 Canny edges", "trunk_blocks": args.blocks, "frozen_blocks": args.freeze_blocks,
            "epochs_run": len(history), "best_val_logcosh": best, **metrics, "history": history,
            "paper_mse": {"day": 0.038, "night": 0.045, "adverse_weather": 0.060}}
    (args.out / "model_card.json").write_text(json.dumps(card, indent=1))
    print(json.dumps({k: v for k, v in card.items() if k != "history"}, indent=1))


def split_by_scene(scene: np.ndarray, rng: np.random.Generator) -> dict[str, np.ndarray]:
    """Frame indices of an 80/10/10 train / val / test split by scene: frames of one scene never straddle splits."""
    scenes = np.unique(scene)
    rng.shuffle(scenes)
    n_tr, n_va = int(0.8 * len(scenes)), int(0.1 * len(scenes))
    split = {"train": scenes[:n_tr], "val": scenes[n_tr:n_tr + n_va], "test": scenes[n_tr + n_va:]}
    return {k: np.flatnonzero(np.isin(scene, v)) for k, v in split.items()}


def frozen_features(model, edges: np.ndarray, freeze_blocks: int):
    """The frozen trunk blocks' output for every frame, computed once (float16): each epoch then only runs the
    later blocks and the heads."""
    import torch

    model.eval()
    t0 = time.time()
    with torch.no_grad():
        feats = torch.cat([model.trunk[:freeze_blocks](model.normalise(torch.from_numpy(edges[s:s + 128]))).half()
                           for s in range(0, len(edges), 128)])
    print(f"cached frozen features {tuple(feats.shape)} in {time.time() - t0:.0f} s")
    return feats


def predict(model, feats, rows: np.ndarray, freeze_blocks: int) -> np.ndarray:
    import torch

    model.eval()
    with torch.no_grad():
        i = torch.from_numpy(rows)
        return torch.cat([model(feats[i[s:s + 512]].float(), start=freeze_blocks)
                          for s in range(0, len(i), 512)]).numpy()


def fit(model, feats, target, idx: dict, freeze_blocks: int, epochs: int, patience: int, batch: int, lr: float,
        rng: np.random.Generator, on_best=None) -> tuple[list[dict], float, dict]:
    """Adam on the log-cosh loss, early stopping after ``patience`` epochs without a better validation loss:
    (history, best validation loss, best state dict). ``on_best(state_dict)`` is called at each new best."""
    import torch

    from topview.vp.cnn import log_cosh

    for p in model.trunk[:freeze_blocks].parameters():
        p.requires_grad = False
    opt = torch.optim.Adam([p for p in model.parameters() if p.requires_grad], lr=lr)
    history, best, best_state, bad = [], np.inf, None, 0
    for epoch in range(epochs):
        model.train()
        for m in model.trunk[:freeze_blocks].modules():
            m.eval()
        perm = torch.from_numpy(rng.permutation(idx["train"]))
        t_ep, total = time.time(), 0.0
        for s in range(0, len(perm), batch):
            b = perm[s:s + batch]
            loss = log_cosh(model(feats[b].float(), start=freeze_blocks), target[b])
            opt.zero_grad()
            loss.backward()
            opt.step()
            total += float(loss.detach()) * len(b)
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
    return history, best, best_state


def test_metrics(pred: np.ndarray, truth: np.ndarray, weather: np.ndarray) -> dict:
    from topview.vp.auto import ray_angle_deg

    angles = [ray_angle_deg(p * [352, 288], t * [352, 288], 352, 288) for p, t in zip(pred, truth)]
    return {"test_normalised_mse": float(np.mean((pred - truth) ** 2)),
            "test_normalised_mse_by_weather": {w: float(np.mean((pred[weather == w] - truth[weather == w]) ** 2))
                                               for w in WEATHERS},
            "test_median_angle_deg_at_bottom_centre": float(np.median(angles)), "test_frames": int(len(pred))}


def evaluate_saved(args, data: dict, idx: dict, n_scenes: int) -> None:
    from topview.vp.cnn import CnnVP, load_model

    model = CnnVP(args.out / "vp_mobilenet_v2.pt", threads=2)
    num_blocks = int(load_model(args.out / "vp_mobilenet_v2.pt").num_blocks)
    test = idx["test"]
    pred = np.concatenate([model.predict_normalised(data["edges"][test[s:s + 64]]) for s in range(0, len(test), 64)])
    history = []
    if args.history_log and args.history_log.exists():
        history = [json.loads(line) for line in args.history_log.read_text().splitlines() if line.startswith("{")]
    card = {"data": f"{len(data['vp'])} synthetic frames from {n_scenes} scenes (topview.synth), day/night/rain; "
                    f"split 80/10/10 by scene", "input": "grey 300x300 Canny edges",
            "trunk_blocks": num_blocks, "frozen_blocks": args.freeze_blocks,
            "epochs_run": len(history), "stopped": "by hand at the session's time limit, not by early stopping"
            if history else None,
            "best_val_logcosh": min((h["val_logcosh"] for h in history), default=None),
            **test_metrics(pred, data["vp"][test], data["weather"][test]),
            "paper_mse": {"day": 0.038, "night": 0.045, "adverse_weather": 0.060}, "history": history}
    (args.out / "model_card.json").write_text(json.dumps(card, indent=1))
    print(json.dumps({k: v for k, v in card.items() if k != "history"}, indent=1))


if __name__ == "__main__":
    main()
