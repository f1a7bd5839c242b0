"""Datasets derived for LeRobot policies, through LeRobot's own editing tools.

LeRobot's ACT and Diffusion read ``observation.state``, ``observation.environment_state`` and the
cameras; ``observation.tactile_force`` reaches them and is ignored. :func:`policy_dataset` writes a copy
of a recording with the cameras kept or dropped and the tactile force kept as its own feature, dropped, or
appended to ``observation.state`` (``touch="state"``; evaluate such a policy with the env plugin's
``--env.touch_in_state=true``, which ``vtdata eval-policy`` sets from the policy's state size).
"""

from __future__ import annotations

import logging
import shutil
from pathlib import Path

import numpy as np

from vtdata.dataset import schema
from vtdata.dataset.reader import VtDataset
from vtdata.errors import VtdataError

logger = logging.getLogger(__name__)

TOUCH = ("feature", "none", "state")


def policy_dataset(src: Path, dst: Path, *, cameras: bool = True, touch: str = "feature") -> Path:
    """Write ``dst``: ``src`` with its cameras (``cameras=False``: none of them) and its tactile force as
    ``touch`` says: ``feature`` (``observation.tactile_force`` as recorded), ``none`` (removed) or ``state``
    (appended to ``observation.state``, names ``<finger>.normal|shear_x|shear_y``, stats recomputed).

    Raises:
        VtdataError: ``touch`` is not one of :data:`TOUCH`, or ``dst`` exists.
    """
    from lerobot.datasets.dataset_tools import add_features, recompute_stats, remove_feature
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    if touch not in TOUCH:
        raise VtdataError(f"Unknown touch {touch!r}. Valid: {', '.join(TOUCH)}")
    src, dst = Path(src), Path(dst)
    if dst.exists():
        raise VtdataError(f"{dst} already exists: remove it or pick another folder")
    ds = VtDataset(src)
    dropped = [] if cameras else list(ds.video_keys)
    if touch == "none":
        dropped.append(schema.FORCE_KEY)
    if touch == "state":
        dropped.append(schema.STATE_KEY)
    source = LeRobotDataset(f"vtdata/{src.name}", root=src, video_backend="pyav")
    if not dropped:
        shutil.copytree(src, dst)
        return dst
    if touch != "state":
        remove_feature(source, dropped, output_dir=dst, repo_id=f"vtdata/{dst.name}")
        return dst
    table = source.hf_dataset.with_format("numpy")
    index = np.asarray(table["index"])
    order = np.argsort(index)
    state = np.stack(table[schema.STATE_KEY])[order].astype(np.float32)  # (N, S)
    force = np.stack(table[schema.FORCE_KEY])[order].reshape(len(index), -1).astype(np.float32)  # (N, 3 F)
    feature = dict(source.meta.features[schema.STATE_KEY])
    feature.update(shape=[state.shape[1] + force.shape[1]],
                   names=[*feature["names"], *source.meta.features[schema.FORCE_KEY]["names"]])  # fmt: skip
    staging = dst.with_name(dst.name + ".staging")
    shutil.rmtree(staging, ignore_errors=True)
    try:
        without = remove_feature(source, dropped, output_dir=staging, repo_id=f"vtdata/{dst.name}-staging")
        added = add_features(without, {schema.STATE_KEY: (np.concatenate([state, force], axis=1), feature)},
                             output_dir=dst, repo_id=f"vtdata/{dst.name}")  # fmt: skip
        recompute_stats(added)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    logger.info("%s: %s with the tactile force in %s", dst, src, schema.STATE_KEY)
    return dst
