"""Where the project's .msg definitions are, and a rosbags typestore with them registered."""
from __future__ import annotations

from functools import lru_cache
from pathlib import Path
from typing import Any

MAGLEV_TYPES = ("SuspensionSensors", "ActuatorCommand", "PlantState", "LoopStatus", "RunEvent", "GuidewayState",
               "PlantStateBatch", "LoopStatusBatch", "BodyPitchSensors", "PitchState")


def msg_dir() -> Path | None:
    """maglev_msgs/msg of the source tree, else of an installed (ament) maglev_msgs, else None."""
    src = Path(__file__).resolve().parents[2] / "maglev_msgs" / "msg"
    if src.is_dir():
        return src
    try:
        from ament_index_python.packages import get_package_share_directory
        share = Path(get_package_share_directory("maglev_msgs")) / "msg"
        return share if share.is_dir() else None
    except Exception:  # noqa: BLE001 - no ament index: no installed messages
        return None


def maglev_types(directory: Path | None = None) -> dict[str, Any]:
    """rosbags type definitions of the project's messages (empty if none found)."""
    from rosbags.typesys import get_types_from_msg

    directory = directory or msg_dir()
    types: dict[str, Any] = {}
    if directory is None:
        return types
    for name in MAGLEV_TYPES:
        path = directory / f"{name}.msg"
        if path.exists():
            types.update(get_types_from_msg(path.read_text(encoding="utf-8"), f"maglev_msgs/msg/{name}"))
    return types


@lru_cache(maxsize=4)
def maglev_typestore(directory: Path | None = None):
    """rosbags typestore (ROS 2 Humble std types) with the project's messages registered;
    built once per process and directory (a numeric run or a recorder takes ~40 ms to build
    one): callers read it, none registers more types into it."""
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_HUMBLE)
    types = maglev_types(directory)
    if len(types) < len(MAGLEV_TYPES):
        raise FileNotFoundError(f"maglev_msgs .msg files not found (looked in {directory or msg_dir()})")
    store.register(types)
    return store
