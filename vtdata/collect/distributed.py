"""``vtdata record --ray [ADDRESS]``: the episodes of one recording as Ray tasks on a Ray cluster.

The episodes are planned as in one process and cut into batches of ``ray_batch``; each batch is one Ray
task that records into its own shard, ``OUT.shards/shard-KKK`` (so ``OUT`` must be on storage every node
sees: NFS, a shared disk; a node writes only its shards). A task that fails is retried (``max_retries``);
a retry resumes its shard, so the episodes it had finished are kept and none is recorded twice. When all
tasks are done the shards are merged in batch order exactly as ``--workers`` merges them
(:mod:`vtdata.collect.parallel`), so the dataset is the one ``--workers 1`` writes.

Starting a cluster: ``ray start --head --port 6379`` on one machine, ``ray start --address HEAD:6379`` on
each other, then ``vtdata record ... --ray HEAD:6379`` (``--ray`` alone: ``auto``, the cluster this machine
belongs to; ``--ray local``: a one-machine cluster started for the run).
"""

from __future__ import annotations

import dataclasses
import logging
import os
from pathlib import Path
from typing import Any

from tqdm import tqdm

from teleop.env import EnvConfig, SimEnv
from vtdata.collect.merge import merge_shards, shards_root
from vtdata.collect.parallel import open_output, record_shard
from vtdata.collect.record import RecordConfig, record_jobs
from vtdata.dataset.reader import EpisodeRecord, VtDataset
from vtdata.dataset.recorder import Recorder
from vtdata.errors import VtdataError

logger = logging.getLogger(__name__)

RETRIES = 3  # attempts of a failed batch after the first
FAIL_ONCE = "VTDATA_FAIL_ONCE"  # fault injection for tests: a file path; the first task to find it absent
# creates it and fails after saving its first episode, so its retry must resume the shard


def _ray() -> Any:
    try:
        import ray
    except ImportError:
        raise VtdataError("--ray needs Ray: pip install 'vtdata[ray]' (or pip install ray)") from None
    return ray


def record_batch(shard: str, jobs: list, config: RecordConfig, env_config: EnvConfig) -> int:
    """One Ray task: record ``jobs`` into ``shard``, resuming what an earlier attempt saved there.
    Returns the episodes the shard holds."""
    root = Path(shard)
    exist = "resume" if root.is_dir() and any(root.iterdir()) else "error"
    marker = os.environ.get(FAIL_ONCE)

    def rest(env: SimEnv, recorder: Recorder) -> list:
        done = recorder.num_episodes
        if marker and not Path(marker).exists() and done < len(jobs) - 1:
            Path(marker).write_text(shard)
            record_jobs(env, recorder, recorder.spec, jobs[done : done + 1], config)
            raise RuntimeError(f"injected failure after an episode of {shard} ({FAIL_ONCE})")
        return jobs[done:]

    return record_shard(root, jobs, config, env_config, exist=exist, before=rest)


def record_ray(config: RecordConfig, env_config: EnvConfig, progress: bool = True) -> list[EpisodeRecord]:
    """:func:`~vtdata.collect.record.record` as Ray tasks (see the module docstring)."""
    ray = _ray()
    address = None if config.ray == "local" else config.ray
    if not ray.is_initialized():
        ray.init(address=address, log_to_driver=False, logging_level=logging.WARNING)
    env, _, recorder, start, jobs = open_output(config, env_config)
    env.close()  # the tasks build their own
    size = config.ray_batch
    batches = [jobs[i : i + size] for i in range(0, len(jobs), size)]
    root = shards_root(config.out).resolve()
    root.mkdir(parents=True, exist_ok=True)
    task = ray.remote(num_cpus=1, max_retries=RETRIES, retry_exceptions=True)(record_batch)
    one = dataclasses.replace(config, workers=1, ray=None, exist="error")
    refs = {task.remote(str(root / f"shard-{k:03d}"), batch, one, env_config): len(batch) for k, batch in enumerate(batches)}  # fmt: skip
    bar = tqdm(total=len(jobs), desc=f"record {config.task} on ray", unit="ep", disable=not progress)
    errors: list[str] = []
    try:
        waiting = list(refs)
        while waiting:
            ready, waiting = ray.wait(waiting, num_returns=1)
            try:
                ray.get(ready[0])
            except Exception as exc:  # a batch that failed every retry: its finished episodes stay
                errors.append(str(exc).strip().splitlines()[-1][:300])
            bar.update(refs[ready[0]])
    finally:
        bar.close()
        try:
            merge_shards(config.out)  # every finished episode (each shard repaired: tasks may have died)
        finally:
            recorder.close()
    if errors:
        raise VtdataError(f"{len(errors)} batch(es) failed after {RETRIES} retries: {errors[0]}")
    return list(VtDataset(config.out).episodes())[start:]
