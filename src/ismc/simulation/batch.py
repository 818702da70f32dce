"""Batches of runs in compiled calls: `simulate_batch(configs)`.

The configs are grouped by kernel key (`ismc.simulation.packing.group`: law, command mode,
reference kind, plant layers), each group packed by the same `pack` that `simulate` uses and run
in its compiled `batch_kernel` (numba prange over runs), chunk by chunk. Runs in one call may
differ in anything else, Ts, substeps and latency included: those are per-run arrays. Each run
calls the very `run_one` that `simulate` calls, with its own records and its own random stream,
so run i of a batch is bit for bit `simulate(configs[i])`, whatever the batch, its order or its
chunking. Only the metrics of every run are kept, plus the full records of the runs asked for.
(The Monte Carlo draws that make the configs are in `ismc.experiments.parameters`.)
"""
from __future__ import annotations

import concurrent.futures
import multiprocessing
import os
import sys
from collections.abc import Callable, Sequence

import numpy as np

from ismc.errors import ParameterError, check_int_range
from ismc.simulation import layout as L
from ismc.simulation.config import SimulationConfig
from ismc.simulation.kernel import kernel
from ismc.simulation.metrics import N_METRICS
from ismc.simulation.packing import group, pack
from ismc.simulation.result import BatchResult, SimulationResult, metrics_dict

__all__ = ["simulate_batch", "BatchResult", "DEFAULT_CHUNK_SIZE"]

DEFAULT_CHUNK_SIZE = 512
_STATUS_LOOKUP = np.array([L.STATUS_NAMES[k] for k in sorted(L.STATUS_NAMES)])


def _record_indices(record, b: int) -> np.ndarray:
    if record is None:
        return np.empty(0, dtype=np.int64)
    if isinstance(record, (str, bytes)) or not isinstance(record, (Sequence, np.ndarray, range)):
        raise ParameterError(f"record must be a sequence of run indices, got {type(record).__name__}")
    out = []
    for r in record:
        if isinstance(r, (bool, np.bool_)) or not isinstance(r, (int, np.integer)) or not 0 <= r < b:
            raise ParameterError(f"record must hold run indices in [0, {b - 1}], got {r!r}")
        out.append(int(r))
    if len(set(out)) != len(out):
        raise ParameterError(f"record must not repeat a run index, got {list(record)!r}")
    return np.array(sorted(out), dtype=np.int64)


def _progress_callback(progress):
    if progress is True:
        from tqdm import tqdm
        bar = tqdm(unit="run", file=sys.stderr)
        return bar, bar.update
    if progress is False or progress is None:
        return None, None
    if callable(progress):
        return None, progress
    raise ParameterError(f"progress must be a bool or a callable, got {type(progress).__name__}")


def _compiled_on_disk(module) -> bool:
    """Whether numba's on-disk cache already holds a compiled `batch_kernel` of this module."""
    # numba's cache has no public "is it cached" query; its index file is the cache's own record
    # (a stale index only means the caller compiles, as without this check)
    cache = getattr(module.batch_kernel, "_cache", None)
    index = getattr(getattr(cache, "_cache_file", None), "_index_path", None) or getattr(cache, "_index_path", None)
    return index is not None and os.path.exists(index)


def _compile_one(config: SimulationConfig) -> None:
    simulate_batch([config])


def precompile(configs: Sequence[SimulationConfig], *, workers: int | None = None) -> int:
    """Compile the batch kernels `configs` need and numba's disk cache lacks, in parallel.

    numba compiles one function on one core; a comparison of ten laws needs about twenty
    kernels (about 10 s each), so on a cold cache the compile, not the simulation, is most of
    the wall time. Each missing kernel is compiled in a worker process (spawned, so no numba
    thread pool is forked) by running one of its configs; the caller then loads it from the
    cache. workers: default the usable cores. Returns the number of kernels compiled; with a
    warm cache (or one missing kernel, or one worker) it starts no process and returns 0 or
    leaves the compile to the caller."""
    missing = []
    for key, members in group(configs).items():
        if not _compiled_on_disk(kernel(key)):
            missing.append(configs[members[0]])
    if workers is None:
        workers = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    n = min(int(workers), len(missing))
    if n < 2:
        return 0
    with concurrent.futures.ProcessPoolExecutor(max_workers=n, mp_context=multiprocessing.get_context("spawn")) as pool:
        list(pool.map(_compile_one, missing))
    return len(missing)


def simulate_batch(configs: Sequence[SimulationConfig], *, record: Sequence[int] | None = None,
                   chunk_size: int = DEFAULT_CHUNK_SIZE,
                   progress: bool | Callable[[int], object] = False) -> BatchResult:
    """Run B configs in their compiled batch kernels, `chunk_size` runs per compiled call.

    record: indices of the runs whose full time series are kept (default none; each costs
    (n_samples + 1) x N_REC floats). progress: a callback called with the number of runs just
    finished after each chunk, or True for a tqdm bar on stderr. A run that diverges (|e| >
    max_error), runs away (speed > max_speed) or goes non-finite stops and is flagged in
    `status`; the others go on. Neither chunking, grouping nor the company of other runs
    changes a run: run i equals `simulate(configs[i])` bit for bit.

    Examples
    --------
    >>> from ismc.experiments.scenarios import paper_experiment
    >>> from ismc.experiments.parameters import draw_configs
    >>> cfgs = draw_configs(paper_experiment("ismc", "ideal", t_end=2.0), {"mass": (3.0, 4.5)}, 4, seed=1)
    >>> simulate_batch(cfgs).metric("max_error_m").shape
    (4,)
    """
    if isinstance(configs, SimulationConfig) or not isinstance(configs, Sequence):
        raise ParameterError(f"configs must be a sequence of SimulationConfig, got {type(configs).__name__}")
    b = len(configs)
    if b == 0:
        raise ParameterError("configs must hold at least one SimulationConfig, got an empty sequence")
    for i, c in enumerate(configs):
        if not isinstance(c, SimulationConfig):
            raise ParameterError(f"configs[{i}] must be a SimulationConfig, got {type(c).__name__}")
    chunk_size = check_int_range("chunk_size", chunk_size, 1, 10**9)
    rec_runs = set(_record_indices(record, b).tolist())
    metrics = np.zeros((b, N_METRICS))
    status = np.zeros(b, dtype=np.int64)
    done = np.zeros(b, dtype=np.int64)
    recorded: dict[int, SimulationResult] = {}
    bar, callback = _progress_callback(progress)
    if bar is not None:
        bar.total = b
        bar.refresh()
    try:
        for key, members in group(configs).items():
            module = kernel(key)
            for lo in range(0, len(members), chunk_size):
                idx = np.array(members[lo:lo + chunk_size], dtype=np.int64)
                p = pack([configs[i] for i in idx])
                mine = [j for j, i in enumerate(idx) if int(i) in rec_runs]
                rec_index = np.full(idx.size, -1, dtype=np.int64)
                rec_index[mine] = np.arange(len(mine))
                rows = int(p.n_samples[mine].max()) + 1 if mine else 1
                records = np.full((len(mine), rows, L.N_REC), np.nan)
                m = np.zeros((idx.size, N_METRICS))
                st = np.zeros(idx.size, dtype=np.int64)
                dn = np.zeros(idx.size, dtype=np.int64)
                module.batch_kernel(p.PP, p.CP, p.RP, p.X0, p.n_samples, p.substeps, p.ticks, p.seeds,
                                    p.window_start, p.max_error, p.max_speed, rec_index, records, m, st, dn)
                metrics[idx] = m
                status[idx] = st
                done[idx] = dn
                for r, j in enumerate(mine):
                    run = int(idx[j])
                    n = int(p.n_samples[j])
                    recorded[run] = SimulationResult(
                        record=records[r, :n + 1].copy(), config=configs[run],
                        status=L.STATUS_NAMES[int(st[j])], samples_done=int(dn[j]),
                        kernel_metrics=metrics_dict(m[j]))
                if callback is not None:
                    callback(int(idx.size))
    finally:
        if bar is not None:
            bar.close()
    return BatchResult(configs=tuple(configs), metrics=metrics, status=_STATUS_LOOKUP[status],
                       samples_done=done, recorded=recorded)
