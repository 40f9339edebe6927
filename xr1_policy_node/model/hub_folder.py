"""The release's Hugging Face model folder (as `hf download` leaves it), read as data only.

    config.json                         {"model_type": ..., "auto_map": {"AutoModel": ...}, ...}
    model.safetensors                   or model-0000k-of-0000n.safetensors + model.safetensors.index.json
    modeling_*.py, processing_*.py      never imported, never read
    processor_config.json / preprocessor_config.json    the normalisation stats, per robot type
    tokenizer.json, tokenizer_config.json, ...

Safetensors files are read with the `safetensors` library, but only after their header has been
checked here against the file's size: a header that claims more bytes than the file holds, a
tensor whose bytes run past the end, or a dtype we do not know is refused before anything is
allocated for it. Tensor names are the release's module names, spelled bare (`dit.layers.0...`,
as the AutoModel's state dict has them) or with the `model.` prefix that the release's
`weight_convert.py` adds; both are accepted, a folder holding both for one tensor is refused.
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch
from safetensors import SafetensorError, safe_open

HUB_CONFIG = "config.json"
SINGLE_FILE = "model.safetensors"
INDEX_FILE = "model.safetensors.index.json"
PROCESSOR_FILES = ("processor_config.json", "preprocessor_config.json")
RELEASE_PREFIX = "model."
MAX_HEADER_BYTES = 100 * 1024**2  # the safetensors library's own cap
# safetensors dtype -> bytes per element; the floating ones are the ones a policy can hold
DTYPE_BYTES = {"F64": 8, "F32": 4, "F16": 2, "BF16": 2, "F8_E4M3": 1, "F8_E5M2": 1,
               "I64": 8, "I32": 4, "I16": 2, "I8": 1, "U64": 8, "U32": 4, "U16": 2, "U8": 1,
               "BOOL": 1}
FLOAT_DTYPES = {"F64": "float64", "F32": "float32", "F16": "float16", "BF16": "bfloat16"}
TORCH_NAMES = {**FLOAT_DTYPES, "F8_E4M3": "float8_e4m3fn", "F8_E5M2": "float8_e5m2", "I64": "int64",
               "I32": "int32", "I16": "int16", "I8": "int8", "U64": "uint64", "U32": "uint32",
               "U16": "uint16", "U8": "uint8", "BOOL": "bool"}
_SHARD_NAME = re.compile(r"^[A-Za-z0-9_.-]+\.safetensors$")


class HubFolderError(ValueError):
    """The folder is not a release model folder, or one of its files is corrupt; the message
    names the file (and the tensor, where there is one)."""


@dataclass(frozen=True)
class TensorEntry:
    file: Path
    name: str  # as spelled in the file
    dtype: str  # safetensors' code: BF16, F32, ...
    shape: tuple[int, ...]


def read_header(path: Path) -> dict[str, TensorEntry]:
    """The tensors a safetensors file declares, checked against its size before any read."""
    try:
        size = path.stat().st_size
        with path.open("rb") as f:
            head = f.read(8)
            if len(head) < 8:
                raise HubFolderError(f"{path}: truncated: {size} bytes, not even a safetensors header length")
            n = int.from_bytes(head, "little")
            if n > size - 8:
                raise HubFolderError(f"{path}: truncated or not safetensors: its header claims {n} bytes, "
                                     f"the file holds {size - 8} after the length field")
            if n > MAX_HEADER_BYTES:
                raise HubFolderError(f"{path}: header of {n} bytes exceeds the {MAX_HEADER_BYTES}-byte cap")
            raw = f.read(n)
    except OSError as e:
        raise HubFolderError(f"{path}: unreadable ({e})") from e
    try:
        header = json.loads(raw)
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise HubFolderError(f"{path}: corrupt safetensors header ({e})") from e
    if not isinstance(header, dict):
        raise HubFolderError(f"{path}: corrupt safetensors header (not an object)")
    data_bytes = size - 8 - n
    out: dict[str, TensorEntry] = {}
    for name, info in header.items():
        if name == "__metadata__":
            continue
        if not isinstance(info, dict) or not isinstance(info.get("shape"), list) \
                or not isinstance(info.get("data_offsets"), list) or len(info["data_offsets"]) != 2:
            raise HubFolderError(f"{path}: tensor {name}: corrupt header entry")
        dtype, shape, (begin, end) = info.get("dtype"), tuple(info["shape"]), info["data_offsets"]
        if dtype not in DTYPE_BYTES:
            raise HubFolderError(f"{path}: tensor {name} has dtype {dtype!r}, expected floating point")
        if not all(isinstance(d, int) and d >= 0 for d in (*shape, begin, end)):
            raise HubFolderError(f"{path}: tensor {name}: corrupt shape or offsets")
        need = math.prod(shape) * DTYPE_BYTES[dtype]
        if end - begin != need:
            raise HubFolderError(f"{path}: tensor {name}: offsets span {end - begin} bytes, its "
                                 f"{dtype} shape {list(shape)} needs {need}")
        if end > data_bytes:
            raise HubFolderError(f"{path}: truncated: tensor {name} ends at byte {end} of the data, "
                                 f"the file holds {data_bytes}")
        out[name] = TensorEntry(path, name, dtype, shape)
    return out


def _read_json(path: Path) -> Any:
    try:
        return json.loads(path.read_text())
    except (OSError, json.JSONDecodeError, UnicodeDecodeError) as e:
        raise HubFolderError(f"{path}: unreadable JSON ({e})") from e


def is_hub_folder(path: Path) -> bool:
    return path.is_dir() and (path / HUB_CONFIG).is_file() and (
        (path / SINGLE_FILE).is_file() or (path / INDEX_FILE).is_file())


def check_release_config(path: Path, cfg: Any) -> None:
    """A release model's config.json names XR-1 and points AutoModel at its custom code."""
    if not isinstance(cfg, dict):
        raise HubFolderError(f"{path}: not a JSON object")
    auto = cfg.get("auto_map") if isinstance(cfg.get("auto_map"), dict) else {}
    names = [str(cfg.get("model_type", ""))] + [str(a) for a in cfg.get("architectures") or []]
    names += [str(v) for v in auto.values()]
    says_xr1 = any("xr1" in re.sub(r"[-_ ]", "", n.lower()) for n in names)
    if "AutoModel" not in auto or not says_xr1:
        raise HubFolderError(
            f"{path}: model_type {cfg.get('model_type')!r}, architectures {cfg.get('architectures')}: "
            "not a Xiaomi-Robotics-1 model folder (expected an auto_map with AutoModel and a "
            "model_type or architecture naming XR-1; a plain Qwen3-VL folder is for `init --vlm-from`)")


def embedded_vlm_config(cfg: dict[str, Any]) -> dict[str, Any] | None:
    """The Qwen3-VL config inside a release config.json: the object holding text_config and
    vision_config (the config itself, or one of its entries), None where there is none."""
    def is_vlm(d: Any) -> bool:
        return isinstance(d, dict) and isinstance(d.get("text_config"), dict) \
            and isinstance(d.get("vision_config"), dict)
    if is_vlm(cfg):
        return cfg
    return next((v for v in cfg.values() if is_vlm(v)), None)


@dataclass
class HubFolder:
    """A release folder's tensors, by the release's bare names, in file order."""

    root: Path
    config: dict[str, Any]
    tensors: dict[str, TensorEntry]
    weight_files: list[Path] = field(default_factory=list)
    _open: tuple[Path, Any] | None = None  # one safetensors handle at a time: shard by shard

    @classmethod
    def open(cls, root: Path) -> HubFolder:
        config = _read_json(root / HUB_CONFIG)
        check_release_config(root / HUB_CONFIG, config)
        files = _weight_files(root)
        tensors: dict[str, TensorEntry] = {}
        for path, listed in files.items():
            declared = read_header(path)
            for name in listed:
                if name not in declared:
                    raise HubFolderError(f"{path}: tensor {name} listed in {INDEX_FILE} is not in the file")
            for name, entry in declared.items():
                if listed and name not in listed:
                    raise HubFolderError(f"{path}: tensor {name} is not listed for this file in {INDEX_FILE}")
                bare = name[len(RELEASE_PREFIX):] if name.startswith(RELEASE_PREFIX) else name
                if bare in tensors:
                    raise HubFolderError(f"{path}: tensor {name} is also in {tensors[bare].file.name} "
                                         f"(as {tensors[bare].name})")
                tensors[bare] = entry
        if not tensors:
            raise HubFolderError(f"{root}: the safetensors files hold no tensors")
        return cls(root, config, tensors, list(files))

    def load(self, name: str) -> torch.Tensor:
        entry = self.tensors[name]
        if self._open is None or self._open[0] != entry.file:
            self.close()
            try:
                self._open = (entry.file, safe_open(str(entry.file), framework="pt").__enter__())
            except (SafetensorError, OSError, ValueError) as e:
                raise HubFolderError(f"{entry.file}: unreadable safetensors file ({e})") from e
        try:
            return self._open[1].get_tensor(entry.name)
        except (SafetensorError, OSError, ValueError) as e:
            raise HubFolderError(f"{entry.file}: tensor {entry.name} unreadable ({e})") from e

    def equal(self, a: str, b: str, rows: int = 4096) -> bool:
        """Whether two tensors hold the same values, compared a block of rows at a time (a tied
        151,936-row embedding is not loaded twice)."""
        ea, eb = self.tensors[a], self.tensors[b]
        if ea.shape != eb.shape or ea.dtype != eb.dtype:
            return False
        with safe_open(str(ea.file), framework="pt") as fa, safe_open(str(eb.file), framework="pt") as fb:
            sa, sb = fa.get_slice(ea.name), fb.get_slice(eb.name)
            for i in range(0, ea.shape[0] if ea.shape else 1, rows):
                if not torch.equal(sa[i:i + rows], sb[i:i + rows]):
                    return False
        return True

    def close(self) -> None:
        if self._open is not None:
            self._open[1].__exit__(None, None, None)
            self._open = None


def _weight_files(root: Path) -> dict[Path, list[str]]:
    """Each safetensors file -> the tensor names the index lists for it ([] for a single file)."""
    index = root / INDEX_FILE
    if not index.is_file():
        return {root / SINGLE_FILE: []}
    doc = _read_json(index)
    weight_map = doc.get("weight_map") if isinstance(doc, dict) else None
    if not isinstance(weight_map, dict) or not weight_map:
        raise HubFolderError(f"{index}: no weight_map")
    files: dict[Path, list[str]] = {}
    for name, shard in weight_map.items():
        if not isinstance(shard, str) or not _SHARD_NAME.match(shard) or shard.startswith("."):
            raise HubFolderError(f"{index}: shard name {shard!r} for tensor {name} is not a file in the folder")
        path = root / shard
        if not path.is_file():
            raise HubFolderError(f"{index}: shard {shard} (holding {name}) is missing from the folder")
        files.setdefault(path, []).append(name)
    return dict(sorted(files.items()))
