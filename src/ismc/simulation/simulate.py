"""Running one simulation: a batch of one through the same packer and compiled kernel."""
from __future__ import annotations

import functools

import numpy as np

from ismc.errors import fmt_value
from ismc.resources import check_memory
from ismc.simulation import layout as L
from ismc.simulation.ahead import announce
from ismc.simulation.config import SimulationConfig
from ismc.simulation.kernel import kernel
from ismc.simulation.metrics import N_METRICS
from ismc.simulation.packing import kernel_seed, pack
from ismc.simulation.result import SimulationResult, metrics_dict

__all__ = ["simulate", "kernel_seed"]

_REC_ONE = np.zeros(1, dtype=np.int64)        # run 0 writes records[0]
_REC_NONE = np.full(1, -1, dtype=np.int64)    # metrics only


@functools.lru_cache(maxsize=32)
def _pack_cached(config: SimulationConfig):
    return pack([config])


def _packed(config: SimulationConfig):
    """pack([config]), memoized per config (frozen, so equal configs pack alike; the records are
    not written to by the kernel): saves ~0.2 ms of Python per call of a repeated config."""
    try:
        return _pack_cached(config)
    except TypeError:  # an unhashable field value: pack it afresh
        return pack([config])


def check_run(config: SimulationConfig, *, record: bool = True):
    """Every refusal `simulate(config, record=record)` makes before its run, with nothing compiled
    or run (``ismc simulate --check``): the types, the memory of the record, the packing (the
    substep plan, the parameter rows). Returns the packed batch of one."""
    if not isinstance(config, SimulationConfig):
        from ismc.errors import ParameterError
        raise ParameterError(f"config must be a SimulationConfig, got {type(config).__name__}")
    if not isinstance(record, (bool, np.bool_)):
        from ismc.errors import ParameterError
        raise ParameterError(f"record must be True or False, got {fmt_value(record)}")
    if record:  # the record is allocated whole before the run: refuse what will not fit
        check_memory(f"record=True for {config.n_samples} samples", (config.n_samples + 1) * L.N_REC * 8,
                     "use record=False (metrics only) or a shorter t_end")
    return _packed(config)


def simulate(config: SimulationConfig, *, record: bool = True) -> SimulationResult:
    """Run `config` in its compiled loop. With record=False only the metrics are kept.

    Examples
    --------
    >>> from ismc.experiments.scenarios import paper_experiment
    >>> r = simulate(paper_experiment("ismc", "ideal", t_end=2.0))
    >>> r.status, r.error.shape
    ('ok', (41, 2))
    """
    p = check_run(config, record=record)
    records = np.full((1, int(p.n_samples[0]) + 1 if record else 1, L.N_REC), np.nan)
    met = np.zeros((1, N_METRICS))
    status = np.zeros(1, dtype=np.int64)
    done = np.zeros(1, dtype=np.int64)
    # the batch entry point with a batch of one: one compiled entry point per kernel, and run i
    # of a batch is this very call
    module = kernel(p.key)
    announce(module, p.key)
    module.batch_kernel(p.PP, p.CP, p.RP, p.X0, p.n_samples, p.substeps, p.ticks, p.seeds,
                        p.window_start, p.max_error, p.max_speed, _REC_ONE if record else _REC_NONE,
                        records, met, status, done, 0, 1)
    if status[0] == L.STATUS_OK and np.isinf(met[0]).any():  # finite state, overflowing sums
        status[0] = L.STATUS_NONFINITE
    return SimulationResult(record=records[0], config=config, status=L.STATUS_NAMES[int(status[0])],
                            samples_done=int(done[0]), kernel_metrics=metrics_dict(met[0]))
