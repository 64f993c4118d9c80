"""A bag on disk: the .mcap files of a rosbag2 folder (or a single .mcap file) in order, and its
metadata.yaml, each checked before it is read."""
from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import yaml

import snake_msgs_json

from snake_bag import BagError
from snake_bag.core.integrity import MCAP_MAGIC


def check_mcap(path: Path) -> None:
    """Raise BagError unless `path` starts like an MCAP file."""
    try:
        with path.open("rb") as handle:
            magic = handle.read(len(MCAP_MAGIC))
    except OSError as exc:
        raise BagError(f"{path}: cannot read: {exc.strerror}") from None
    if magic != MCAP_MAGIC:
        raise BagError(f"{path}: not an MCAP file (bad magic bytes)")


def find_files(path: Path) -> tuple[Path, list[Path], dict | None]:
    """(bag folder, its MCAP files in order, metadata mapping or None) for a folder or an .mcap path."""
    if not path.exists():
        raise BagError(f"{path}: no such bag (folder or .mcap file)")
    if path.is_file():
        check_mcap(path)
        folder = path.parent
        meta = read_metadata(folder) if (folder / "metadata.yaml").exists() else None
        return folder, [path], meta
    meta_path = path / "metadata.yaml"
    if meta_path.exists():
        meta = read_metadata(path)
        names = meta.get("relative_file_paths") or []
        files = [path / Path(str(name)).name for name in names]
        missing = [str(p) for p in files if not p.exists()]
        if missing:
            raise BagError(f"{path}: metadata.yaml lists missing file(s) {', '.join(missing)}")
        if meta.get("storage_identifier") != "mcap":
            raise BagError(f"{path}: storage {meta.get('storage_identifier')!r} is not supported (only mcap)")
        if not files:
            files = sorted_mcaps(path)
    else:
        meta = None
        files = sorted_mcaps(path)
        if not files:
            raise BagError(f"{path}: not a bag (no metadata.yaml and no .mcap file)")
    for f in files:
        check_mcap(f)
    return path, files, meta


def sorted_mcaps(folder: Path) -> list[Path]:
    """The .mcap files of a folder in split order (name_0, name_1, ... name_10)."""
    def key(p: Path) -> tuple[int, str]:
        m = re.search(r"_(\d+)\.mcap$", p.name)
        return (int(m.group(1)) if m else -1, p.name)
    return sorted(folder.glob("*.mcap"), key=key)


def read_metadata(folder: Path) -> dict[str, Any]:
    """The `rosbag2_bagfile_information` mapping of folder/metadata.yaml, checked."""
    path = folder / "metadata.yaml"
    try:   # someone else's file: size and nesting bounded before yaml (which recurses) parses it
        data = snake_msgs_json.read_yaml_file(path)
    except OSError as exc:
        raise BagError(f"{path}: cannot read: {exc.strerror}") from None
    except snake_msgs_json.PayloadError as exc:
        raise BagError(str(exc)) from None
    except yaml.YAMLError as exc:
        raise BagError(f"{path}: not valid YAML: {exc}") from None
    info = data.get("rosbag2_bagfile_information") if isinstance(data, dict) else None
    if not isinstance(info, dict):
        raise BagError(f"{path}: not rosbag2 metadata (no rosbag2_bagfile_information)")
    version = info.get("version")
    if not isinstance(version, int) or not 4 <= version <= 9:
        raise BagError(f"{path}: rosbag2 metadata version {version!r} is not supported (4..9)")
    return info
