"""Resolve model files by name: explicit path -> $TOPVIEW_MODELS -> user cache -> URL (sha256-checked, pooch)."""

from __future__ import annotations

import hashlib
import os
from functools import lru_cache
from pathlib import Path

from topview.io.manifest import ModelFile

#: Models known without a manifest (the shared offline set). sha256 from shared/models/README.md.
BUILTIN_MODELS: dict[str, ModelFile] = {
    "yolox_nano": ModelFile(file="yolox_nano_416x416.onnx", kind="yolox",
                            sha256="695e750a5d5754bb5a8d5325643b59282191a7e7a564e435a415fd3c578eab14"),
    "yolov8n_int8": ModelFile(file="yolov8n_int8.onnx", kind="ultralytics",
                              sha256="83de8f0d2cd521e00ae2b138c340a03dece35b060b3898509bdc69afff417312"),
    "fastestdet": ModelFile(file="FastestDet.onnx", kind="fastestdet",
                            sha256="31cb14c017fce347cb4c846ec62fdf00d76bb3beecdf4be21e7116ac67feb880"),
    "mobilenet_v2_imagenet": ModelFile(file="mobilenet_v2_imagenet_features.pt", kind="torch",
                                       sha256="2f518e773d4402dde55f981ae3078a72ba95c3adccae1d55051a4be844d50197"),
}


class ModelNotFoundError(FileNotFoundError):
    """No usable copy of a model file anywhere we look (none, or only copies whose sha256 is not the catalogued
    one); says where we looked and how to get it."""


def user_cache_dir() -> Path:
    return Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "topview" / "models"


def sha256_of(path: Path) -> str:
    digest = hashlib.sha256()
    with Path(path).open("rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


@lru_cache(maxsize=64)
def _cached_sha256(path: str, mtime_ns: int, size: int) -> str:
    """sha256 of a file as it was at (mtime, size): each worker hashes a model once, not once a clip."""
    return sha256_of(Path(path))


def _checksum_problem(path: Path, entry: ModelFile) -> str | None:
    """Why ``path`` is not the catalogued file (a partial copy, a corrupt one, another model under its name)."""
    if not entry.sha256:
        return None
    stat = path.stat()
    got = _cached_sha256(str(path), stat.st_mtime_ns, stat.st_size)
    if got == entry.sha256:
        return None
    return f"{path} is not that file: its sha256 is {got[:12]}..., not {entry.sha256[:12]}... ({stat.st_size:,} bytes)"


def resolve_model(name_or_path: str | Path, models: dict[str, ModelFile] | None = None,
                  models_dir: Path | str | None = None, allow_download: bool = True) -> tuple[Path, ModelFile]:
    """Find a model file. ``name_or_path`` is a manifest model name, a file name, or a path.

    Returns the local path and its :class:`ModelFile` entry (kind tells the decoder to use).
    """
    catalogue = {**BUILTIN_MODELS, **(models or {})}
    candidate = Path(name_or_path).expanduser()
    if candidate.suffix and candidate.exists():
        entry = next((m for m in catalogue.values() if m.file == candidate.name), None)
        return candidate, entry or ModelFile(file=candidate.name, kind=_guess_kind(candidate))
    entry = catalogue.get(str(name_or_path)) or next(
        (m for m in catalogue.values() if m.file == str(name_or_path)), None)
    if entry is None:
        raise ModelNotFoundError(
            f"unknown model {str(name_or_path)!r}: not a file, and not a name in the manifest's models "
            f"(known: {', '.join(sorted(catalogue))})")
    searched: list[Path] = []
    unusable: list[str] = []  # copies whose checksum is not the catalogued one
    dirs = [Path(models_dir)] if models_dir else []
    if os.environ.get("TOPVIEW_MODELS"):
        dirs += [Path(d) for d in os.environ["TOPVIEW_MODELS"].split(os.pathsep) if d]
    dirs.append(user_cache_dir())
    for folder in dirs:
        path = folder.expanduser() / entry.file
        searched.append(path)
        if path.is_file():
            problem = _checksum_problem(path, entry)
            if problem is None:
                return path, entry
            unusable.append(problem)
    if entry.url and allow_download:
        import pooch  # lazy: only online users reach this

        path = pooch.retrieve(entry.url, known_hash=f"sha256:{entry.sha256}" if entry.sha256 else None,
                              fname=entry.file, path=user_cache_dir())
        return Path(path), entry
    raise ModelNotFoundError(
        f"model {str(name_or_path)!r} ({entry.file}) {'has no usable copy' if unusable else 'not found'}; looked in: "
        + ", ".join(str(p) for p in searched)
        + "".join(f"; {u}" for u in unusable)
        + ". Put the file in one of these folders, set TOPVIEW_MODELS to the folder that holds it, pass its path, "
        + ("or go online so it can be downloaded from its URL." if entry.url else
           "or give it a url and sha256 under `models:` in data_manifest.yaml so it can be downloaded."))


def _guess_kind(path: Path) -> str:
    name = path.name.lower()
    if name.endswith(".pt"):
        return "torch"
    if "yolox" in name:
        return "yolox"
    if "fastestdet" in name:
        return "fastestdet"
    return "ultralytics"
