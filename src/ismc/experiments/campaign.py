"""Campaigns that survive: a Monte Carlo batch stored chunk by chunk, resumable, on one process
or on a Dask cluster.

A campaign is a `CampaignSpec`: a base configuration (as `SimulationConfig.to_dict()`), the
uniform ranges of the varied parameters, the number of runs, the seed, the controller, and how
many runs keep their time series. It is plain data (dicts, numbers, strings), so it can be
written as JSON or TOML and read back. Its *fingerprint* (SHA-256 of the fields that determine
the results, plus the store's format version) names the campaign in its directory's manifest.

    spec = CampaignSpec.from_config(paper_experiment("ismc", t_end=10.0),
                                    {"mass": (3.0, 4.5)}, runs=4000, seed=7)
    plan = prepare(spec, "out/mc")          # checks everything; changes nothing on disk
    outcome = execute(plan)                 # computes only the runs not stored yet

`execute` draws the runs with `draw_configs` (run i depends only on the spec, never on the
chunking), runs the missing ones chunk by chunk with `simulate_batch` (local engine) or as
Dask tasks (`DaskEngine`), and writes each finished chunk as one atomic Parquet part
(`ismc.io.dataset`), stamped with the campaign's fingerprint, its range and a checksum. On
resume only the parts that verify as this campaign's are kept (`ismc.io.dataset.verify`); the
rest is set aside in ``DIR/_quarantine`` and its runs recomputed. Stopping it at any moment
(SIGKILL included) loses at most the chunks in flight; running `execute(prepare(spec, out))` again computes the rest, and the table read back
equals that of an uninterrupted campaign bit for bit, every run exactly once.

SIGINT / SIGTERM (see `stop_signals`) stop at the next chunk boundary. Chunks are sized from the
measured time per run so that one lasts about `TARGET_CHUNK_S`; a stop takes at most a chunk.
"""
from __future__ import annotations

import contextlib
import hashlib
import json
import math
import os
import signal
import socket
import sys
import threading
import time
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ismc.errors import ParameterError, check_int_range
from ismc.interrupts import deliverable, install, restore
from ismc.io import dataset as ds
from ismc.io.store import RECORD_COLUMNS, to_jsonable
from ismc.resources import available_memory
from ismc.resources import size_text as _size
from ismc.simulation.layout import STATUS_CODES

__all__ = ["FORMAT_NAME", "FORMAT_VERSION", "TARGET_CHUNK_S", "CampaignError", "EngineError", "CampaignSpec",
           "ResourceEstimate", "CampaignPlan", "CampaignOutcome", "ChunkOutput", "ChunkPlanner",
           "LocalEngine", "DaskEngine", "StopRequest", "stop_signals", "prepare", "execute",
           "run_chunk", "estimate_resources", "read_campaign", "check_scheduler"]

FORMAT_NAME = "ismc-campaign"
FORMAT_VERSION = 1
#: Wall time [s] one chunk should take; a stop waits for at most the chunk in flight.
TARGET_CHUNK_S = 0.5
#: Size of the first chunk when the size is measured (it also loads the compiled kernel).
FIRST_CHUNK = 32
MAX_CHUNK = 8192
#: Memory [bytes] the time series of one chunk may take; bounds chunks that hold recorded runs.
RECORD_CHUNK_BYTES = 64 * 2**20
_MEMORY_SAFETY = 1.5


class EngineError(RuntimeError):
    """A chunk failed on the engine (e.g. a Dask task that failed on every worker it was given).
    The parts stored stay intact: the same command resumes."""


class CampaignError(ParameterError):
    """A campaign cannot start as asked. The message is one line naming the option (as the
    `ismc batch` flag: the keyword arguments of `prepare` / `execute` have the same names)."""


# --------------------------------------------------------------------------- the spec

def _plain(obj):
    """A JSON-able deep copy (tuples become lists, non-finite floats strings)."""
    return json.loads(json.dumps(to_jsonable(obj), allow_nan=False))


@dataclass(frozen=True, kw_only=True)
class CampaignSpec:
    """What a campaign computes. Plain data, so it can be stored as JSON or TOML.

    base: the base configuration, `SimulationConfig.to_dict()` (SI units as in the config);
    ranges: {parameter name: (lo, hi)} in the units of `ismc.experiments.parameters.PARAMETERS`
    (or ``law.FIELD``, a dotted path in the law's parameters such as ``law.pid.kp``),
    drawn uniformly in the order given; runs: number of runs N; seed: campaign seed (run i uses
    `SeedSequence(seed).spawn(N)[i]`); controller: "pid" or "ismc", the base's law; record: the
    runs 0..record-1 also keep their full time series. chunk_size: runs per chunk, or None to
    size chunks from the measured time per run; labels: free text (scenario, command, ...).
    chunk_size and labels do not change the results, so they are not part of the fingerprint.

    Examples
    --------
    A campaign of 4 short runs, prepared (checked, nothing written), executed, read back:

    >>> import tempfile
    >>> from ismc.experiments.scenarios import paper_experiment
    >>> base = paper_experiment("ismc", "ideal", t_end=1.0)
    >>> spec = CampaignSpec.from_config(base, {"mass": (3.0, 4.5)}, runs=4, seed=7)
    >>> CampaignSpec.from_dict(spec.to_dict()).fingerprint == spec.fingerprint
    True
    >>> plan = prepare(spec, tempfile.mkdtemp())
    >>> plan.stored, plan.fresh
    (0, True)
    >>> outcome = execute(plan)
    >>> outcome.complete, outcome.stored, outcome.exit_code
    (True, 4, 0)
    >>> manifest, table = read_campaign(plan.out)
    >>> table.num_rows, table.column("status").to_pylist()
    (4, ['ok', 'ok', 'ok', 'ok'])
    """

    base: Mapping[str, Any]
    ranges: Mapping[str, tuple[float, float]]
    runs: int
    seed: int
    controller: str
    record: int = 0
    chunk_size: int | None = None
    labels: Mapping[str, str] = field(default_factory=dict)

    def __post_init__(self):
        from ismc.experiments.parameters import ParameterSpace
        from ismc.simulation.config import SimulationConfig

        if not isinstance(self.base, Mapping):
            raise ParameterError(f"base must be a dict (SimulationConfig.to_dict()), got {type(self.base).__name__}")
        base = _plain(dict(self.base))
        try:
            cfg = SimulationConfig.from_dict(base)
        except (TypeError, KeyError) as exc:
            raise ParameterError(f"base is not a SimulationConfig dict ({exc}); build it with "
                                 "SimulationConfig.to_dict()") from None
        object.__setattr__(self, "base", base)
        space = ParameterSpace(self.ranges)
        space.check(cfg)  # every name exists for this law and every value of its range is valid
        object.__setattr__(self, "ranges", dict(space.ranges))
        object.__setattr__(self, "runs", check_int_range("runs", self.runs, 1, 10**9 - 1))
        object.__setattr__(self, "seed", check_int_range("seed", self.seed, 0, 2**63 - 1))
        if self.controller != cfg.controller.name:
            raise ParameterError(f"controller is {self.controller!r} but the base config's law is "
                                 f"{cfg.controller.name!r}; give the base's controller")
        object.__setattr__(self, "record", check_int_range("record", self.record, 0, self.runs))
        if self.chunk_size is not None:
            object.__setattr__(self, "chunk_size", check_int_range("chunk_size", self.chunk_size, 1, 10**9))
        if not isinstance(self.labels, Mapping):
            raise ParameterError(f"labels must be a dict of strings, got {type(self.labels).__name__}")
        object.__setattr__(self, "labels", {str(k): str(v) for k, v in self.labels.items()})

    @classmethod
    def from_config(cls, base, ranges: Mapping[str, tuple[float, float]], *, runs: int, seed: int,
                    record: int = 0, chunk_size: int | None = None,
                    labels: Mapping[str, str] | None = None) -> "CampaignSpec":
        """The spec of `runs` draws around the `SimulationConfig` `base`."""
        return cls(base=base.to_dict(), ranges=ranges, runs=runs, seed=seed,
                   controller=base.controller.name, record=record, chunk_size=chunk_size,
                   labels=labels or {})

    def base_config(self):
        """The base `SimulationConfig`."""
        from ismc.simulation.config import SimulationConfig
        return SimulationConfig.from_dict(self.base)

    def identity(self) -> dict:
        """The fields that determine the results, with the store's format: what is hashed."""
        return {"format": FORMAT_NAME, "format_version": FORMAT_VERSION, "base": self.base,
                "ranges": [[k, lo, hi] for k, (lo, hi) in self.ranges.items()], "runs": self.runs,
                "seed": self.seed, "controller": self.controller, "record": self.record}

    @property
    def fingerprint(self) -> str:
        """SHA-256 (hex) of the canonical JSON of `identity()`."""
        text = json.dumps(_plain(self.identity()), sort_keys=True, separators=(",", ":"), allow_nan=False)
        return hashlib.sha256(text.encode()).hexdigest()

    def to_dict(self) -> dict:
        """Plain data: {base, ranges: {name: [lo, hi]}, runs, seed, controller, record,
        chunk_size, labels}; `from_dict` inverts it."""
        return {"base": self.base, "ranges": {k: [lo, hi] for k, (lo, hi) in self.ranges.items()},
                "runs": self.runs, "seed": self.seed, "controller": self.controller,
                "record": self.record, "chunk_size": self.chunk_size, "labels": dict(self.labels)}

    @classmethod
    def from_dict(cls, d: Mapping) -> "CampaignSpec":
        """The spec of `to_dict`'s plain data (or an experiment file's table); unknown keys and
        wrong types raise a ParameterError naming them."""
        if not isinstance(d, Mapping):
            raise ParameterError(f"a campaign spec must be a dict, got {type(d).__name__}")
        unknown = set(d) - {"base", "ranges", "runs", "seed", "controller", "record", "chunk_size", "labels"}
        if unknown:
            raise ParameterError(f"unknown key(s) in the campaign spec: {', '.join(sorted(map(str, unknown)))}")
        missing = [k for k in ("base", "runs", "seed", "controller") if k not in d]
        if missing:
            raise ParameterError(f"the campaign spec needs the key(s) {', '.join(missing)} (see "
                                 "CampaignSpec.to_dict)")
        ranges = d.get("ranges", {})
        if not isinstance(ranges, Mapping):
            raise ParameterError(f"ranges must be a table {{name: [lo, hi]}}, got {type(ranges).__name__}")
        for k, v in ranges.items():
            if not isinstance(v, (list, tuple)):
                raise ParameterError(f"range of {k} must be a pair [lo, hi] of numbers, got {v!r}")
        return cls(base=d["base"], ranges={k: tuple(v) for k, v in ranges.items()}, runs=d["runs"],
                   seed=d["seed"], controller=d["controller"], record=d.get("record", 0),
                   chunk_size=d.get("chunk_size"), labels=d.get("labels", {}))


def _differences(spec: CampaignSpec, other: Mapping) -> str:
    """What differs between the stored spec dict `other` and `spec`, e.g.
    "there: seed 3, runs 4000; asked: seed 8, runs 10"."""
    mine = spec.to_dict()
    there, asked = [], []
    for key in ("controller", "runs", "seed", "record", "ranges", "base"):
        a, b = _plain(other.get(key)), _plain(mine[key])
        if a != b:
            if key == "base":
                there.append("another base config")
                asked.append("this base config")
            else:
                there.append(f"{key} {a}")
                asked.append(f"{key} {b}")
    if not there:
        return "another format version"
    return f"there: {', '.join(there)}; asked: {', '.join(asked)}"


# --------------------------------------------------------------------------- resources

@dataclass(frozen=True)
class ResourceEstimate:
    """Approximate needs of the runs still to compute [bytes], and what is free [bytes].

    memory: configurations held (measured per config on a sample) plus one chunk's arrays and
    time series; disk: run rows (one per run, uncompressed upper bound), part footers and the
    time series of `record` runs, (n_samples + 1) rows of 2 + N_REC float64 each."""

    memory: int
    disk: int
    records_disk: int            # the part of `disk` that the recorded runs' time series take
    free_memory: int | None      # available memory (None where the platform does not say)
    free_disk: int               # free space on the file system of the campaign directory

    def line(self) -> str:
        """One line for the user: the needs and what is free, in kB / MB / GB."""
        free_mem = "unknown" if self.free_memory is None else _size(self.free_memory)
        return (f"needs about {_size(self.memory)} of memory and {_size(self.disk)} of disk "
                f"(time series {_size(self.records_disk)}); free: {free_mem} memory, "
                f"{_size(self.free_disk)} disk")


def _free_disk(path: Path) -> int:
    import shutil
    p = path.absolute()
    while not p.exists():
        p = p.parent
    return shutil.disk_usage(p).free


def _config_bytes(spec: CampaignSpec, base) -> int:
    """Measured memory [bytes] of one drawn configuration (tracemalloc over a small draw)."""
    import tracemalloc

    from ismc.experiments.parameters import draw_configs
    n = min(spec.runs, 64)
    started = not tracemalloc.is_tracing()
    if started:
        tracemalloc.start()
    try:
        before = tracemalloc.get_traced_memory()[0]
        sample = draw_configs(base, spec.ranges, n, spec.seed)
        used = tracemalloc.get_traced_memory()[0] - before
    finally:
        if started:
            tracemalloc.stop()
    del sample
    return max(256, int(used / n))


def estimate_resources(spec: CampaignSpec, out: Path, *, runs_to_do: int, records_to_do: int,
                       config_bytes: int, n_samples: int) -> ResourceEstimate:
    """What the `runs_to_do` missing runs (of which `records_to_do` keep time series) need."""
    from ismc.simulation.metrics import N_METRICS
    from ismc.simulation import layout as L

    n_cols = 4 + len(spec.ranges) + N_METRICS
    chunk = spec.chunk_size or 256
    parts = math.ceil(runs_to_do / chunk) if runs_to_do else 0
    record_row = (n_samples + 1) * (2 + L.N_REC) * 8
    records_disk = records_to_do * record_row
    disk = runs_to_do * (n_cols * 8 + 16) + parts * 8192 + records_disk
    rec_in_chunk = min(records_to_do, max(1, RECORD_CHUNK_BYTES // record_row), chunk)
    memory = (spec.runs * config_bytes + min(spec.runs, MAX_CHUNK) * n_cols * 8 * 4
              + rec_in_chunk * record_row * 3)
    return ResourceEstimate(memory=int(memory * _MEMORY_SAFETY), disk=int(disk),
                            records_disk=int(records_disk), free_memory=available_memory(),
                            free_disk=_free_disk(out))


def _check_fits(est: ResourceEstimate, spec: CampaignSpec, out: Path) -> None:
    if est.free_memory is not None and est.memory > est.free_memory:
        raise CampaignError(f"--runs {spec.runs} needs about {_size(est.memory)} of memory but only "
                            f"{_size(est.free_memory)} is available; split the campaign into smaller ones")
    if est.disk > est.free_disk:
        what = (f"--record {spec.record}" if est.records_disk > est.disk / 2 else f"--runs {spec.runs}")
        raise CampaignError(f"{what} needs about {_size(est.disk)} of disk but only "
                            f"{_size(est.free_disk)} is free under --out {str(out)!r}; "
                            f"{'lower --record' if what.startswith('--record') else 'choose another --out'}")


# --------------------------------------------------------------------------- plan

@dataclass(frozen=True, eq=False)
class CampaignPlan:
    """A checked campaign, ready for `execute`: the spec, its directory, what is stored there
    (`stored` runs), what to do with the directory (`fresh`: create or clear it) and the
    resource estimate."""

    spec: CampaignSpec
    out: Path                # the campaign directory
    fresh: bool
    overwrite: bool          # clear a directory holding another campaign or foreign files
    stored: int
    estimate: ResourceEstimate
    n_samples: int           # control periods per run (the base's t_end / ts)
    set_aside: int = 0       # files in `out` that are not this campaign's parts (execute moves them)

    def line(self) -> str:
        """The line printed before any work: runs to compute (resuming or not) and resources."""
        todo = self.spec.runs - self.stored
        head = (f"{todo} of {self.spec.runs} runs to compute"
                + (f" ({self.stored} already stored, resuming)" if self.stored else "")
                + (f" ({self.set_aside} file(s) to set aside in {ds.QUARANTINE_DIR})" if self.set_aside else ""))
        return f"{head}; {self.estimate.line()}"


def prepare(spec: CampaignSpec, out: str | os.PathLike, *, overwrite: bool = False) -> CampaignPlan:
    """Check a campaign before any work, without changing anything on disk (`out`'s
    writability is tried with a temporary file, removed at once).

    Raises CampaignError (one line naming the flag) if `out` is a file, holds another campaign
    or files that are not a campaign (unless `overwrite`), or if the runs will not fit in free
    memory or disk; ParameterError if a range is not allowed for the base config."""
    from ismc.experiments.parameters import ParameterSpace

    from ismc.resources import check_output_dir

    if not isinstance(spec, CampaignSpec):
        raise ParameterError(f"spec must be a CampaignSpec, got {type(spec).__name__}")
    if isinstance(out, (str, os.PathLike)) and os.fspath(out) and ds.directory_state(out) == "not-a-directory":
        raise CampaignError(f"--out {os.fspath(out)!r} is a file, not a directory; choose another --out")
    out = check_output_dir("--out", out, campaign=True)
    base = spec.base_config()
    ParameterSpace(spec.ranges).check(base)
    state = ds.directory_state(out)
    stored = 0
    fresh = True
    if state == "not-a-directory":
        raise CampaignError(f"--out {str(out)!r} is a file, not a directory; choose another --out")
    if state == "foreign" and not overwrite:
        raise CampaignError(f"--out {str(out)!r} holds files that are not an ismc campaign; choose "
                            "another --out, or pass --overwrite to replace them")
    verified = None
    if state == "dataset":
        manifest = ds.check_manifest(ds.read_manifest(out), out)
        if manifest.get("fingerprint") != spec.fingerprint:
            if not overwrite:
                other = manifest.get("spec") if isinstance(manifest.get("spec"), Mapping) else {}
                raise CampaignError(f"--out {str(out)!r} holds another campaign ({_differences(spec, other)}); "
                                    "choose another --out, or pass --overwrite to replace it")
        elif not overwrite:
            fresh = False
            # read only: what fails is set aside by execute, under the directory's lock
            verified = ds.verify(out, _expectation(spec), quarantine=False)
            stored = verified.stored
    records_stored = 0 if fresh else sum(min(p.hi, spec.record) - p.lo for p in verified.parts
                                         if p.lo < spec.record)
    est = estimate_resources(spec, out, runs_to_do=spec.runs - stored,
                             records_to_do=spec.record - records_stored,
                             config_bytes=_config_bytes(spec, base), n_samples=base.n_samples)
    _check_fits(est, spec, out)
    return CampaignPlan(spec=spec, out=out, fresh=fresh, overwrite=overwrite, stored=stored,
                        estimate=est, n_samples=base.n_samples,
                        set_aside=len(verified.set_aside) if verified else 0)


# --------------------------------------------------------------------------- one chunk

@dataclass(frozen=True, eq=False)
class ChunkOutput:
    """What a chunk of runs [lo, hi) produced, ready to store: `columns` {name: (hi - lo,)}
    one row per run; `records` {name: (R,)} the time series of its recorded runs (or None);
    `wall_s` the time the chunk took [s]; `host`, `pid` where it ran; `ismc_version`."""

    lo: int
    hi: int
    columns: dict[str, np.ndarray]
    records: dict[str, np.ndarray] | None
    wall_s: float
    host: str
    pid: int
    ismc_version: str


_KERNEL_LOCK = threading.Lock()  # one compiled batch call at a time per process


def run_chunk(configs, lo: int, *, record: int, names: tuple[str, ...],
              threads: int | None = None) -> ChunkOutput:
    """Run `configs` (runs lo, lo+1, ...) with `simulate_batch` and return their columns.

    record: runs with index < record keep their time series; names: the varied parameters,
    read back from each config (`parameter_value`); threads: numba threads for this call (None:
    leave as is). The same function serves every engine, so a run's bits never depend on where
    it ran. One call at a time per process (a lock), as numba's parallel kernel wants."""
    import ismc
    from ismc.experiments.parameters import parameter_value
    from ismc.simulation.batch import simulate_batch

    t0 = time.perf_counter()
    n = len(configs)
    hi = lo + n
    rec = list(range(0, max(0, min(record, hi) - lo)))
    with _KERNEL_LOCK:
        if threads is not None:
            import numba
            numba.set_num_threads(max(1, min(int(threads), numba.config.NUMBA_NUM_THREADS)))
        batch = simulate_batch(list(configs), record=rec, chunk_size=max(1, n))
    columns = {"run": np.arange(lo, hi, dtype=np.int64), "seed": batch.seeds}
    for name in names:
        columns[name] = np.array([parameter_value(c, name) for c in configs], dtype=np.float64)
    for j, name in enumerate(batch.metric_names):
        columns[name] = np.ascontiguousarray(batch.metrics[:, j])
    columns["status"] = np.asarray(batch.status)
    columns["samples_done"] = np.asarray(batch.samples_done, dtype=np.int64)
    records = None
    if rec:
        recs = [batch.records(i).record for i in rec]
        rows = np.concatenate(recs)
        records = {"run": np.repeat(np.arange(lo, lo + len(rec), dtype=np.int64), [r.shape[0] for r in recs]),
                   "k": np.concatenate([np.arange(r.shape[0], dtype=np.int64) for r in recs])}
        records.update({c: np.ascontiguousarray(rows[:, j]) for j, c in enumerate(RECORD_COLUMNS)})
    return ChunkOutput(lo=lo, hi=hi, columns=columns, records=records,
                       wall_s=time.perf_counter() - t0, host=socket.gethostname(), pid=os.getpid(),
                       ismc_version=ismc.__version__)


# --------------------------------------------------------------------------- chunking

class ChunkPlanner:
    """Hands out the missing runs as chunks [lo, hi), in order.

    With a fixed `size`, every chunk has that size (cut at the gaps' ends). Otherwise the first
    chunk has `FIRST_CHUNK` runs and each later one is sized from the last measured time per
    run so that it takes about `target_s` (at most 4x the previous size, at most `MAX_CHUNK`).
    Chunks that hold recorded runs are capped so their time series stay under
    `RECORD_CHUNK_BYTES`."""

    def __init__(self, gaps: list[tuple[int, int]], *, size: int | None, target_s: float = TARGET_CHUNK_S,
                 record: int = 0, record_row_bytes: int = 0, per_run_hint: float | None = None):
        self._gaps = list(gaps)
        self._fixed = size
        self._size = size or FIRST_CHUNK
        self.target_s = target_s
        self.per_run_s: float | None = None
        self._skip_first = False
        if size is None and per_run_hint is not None and per_run_hint > 0:
            # a resumed campaign starts at the size its last session measured; the first chunk
            # of a process also loads the compiled kernel, so its time is not a measurement
            self._size = max(1, min(int(target_s / per_run_hint), MAX_CHUNK))
            self.per_run_s = per_run_hint
            self._skip_first = True
        self._record = record
        self._rec_cap = max(1, RECORD_CHUNK_BYTES // record_row_bytes) if record_row_bytes else MAX_CHUNK

    def measured(self, runs: int, wall_s: float) -> None:
        """Feed back that `runs` runs took `wall_s` seconds."""
        if runs <= 0 or wall_s <= 0:
            return
        if self._skip_first:
            self._skip_first = False
            return
        self.per_run_s = wall_s / runs
        if self._fixed is None:
            want = int(self.target_s / self.per_run_s)
            self._size = max(1, min(want, 4 * self._size, MAX_CHUNK))

    def next(self) -> tuple[int, int] | None:
        """The next chunk, or None when every missing run has been handed out."""
        if not self._gaps:
            return None
        lo, end = self._gaps[0]
        size = self._size
        if lo < self._record:
            size = min(size, self._rec_cap)
        hi = min(end, lo + size)
        if hi == end:
            self._gaps.pop(0)
        else:
            self._gaps[0] = (hi, end)
        return lo, hi


# --------------------------------------------------------------------------- stopping

class StopRequest:
    """Set by the first SIGINT / SIGTERM: the campaign stops at the next chunk boundary.
    `signum` is the signal received (None: no stop asked); a second signal raises
    KeyboardInterrupt at once (the parts stored stay intact)."""

    def __init__(self):
        self.signum: int | None = None

    def __bool__(self) -> bool:
        return self.signum is not None

    def request(self, signum: int = signal.SIGINT) -> None:
        """Ask the campaign to stop at the next chunk, as if `signum` had been received."""
        self.signum = signum

    @property
    def exit_code(self) -> int:
        """128 + signal number: 130 for SIGINT, 143 for SIGTERM."""
        return 128 + int(self.signum or 0)

    @property
    def name(self) -> str:
        """The signal's name ("SIGINT", "SIGTERM"), or "" when no stop was asked."""
        return signal.Signals(self.signum).name if self.signum else ""


@contextlib.contextmanager
def stop_signals(stop: StopRequest) -> Iterator[StopRequest]:
    """Within the block, SIGINT and SIGTERM set `stop` instead of killing the process (main
    thread only; elsewhere a no-op; an ignored SIGINT is left ignored). The previous handlers
    come back at the end."""
    if threading.current_thread() is not threading.main_thread():
        yield stop
        return

    @deliverable  # the second signal may land where an exception cannot propagate (ismc.interrupts)
    def handler(signum, frame):
        if stop:
            raise KeyboardInterrupt
        stop.request(signum)

    old = install(handler)
    try:
        yield stop
    finally:
        restore(old)


# --------------------------------------------------------------------------- engines

class LocalEngine:
    """Chunks run one after the other in this process, on numba's threads."""

    name = "local"
    target_s = TARGET_CHUNK_S

    @contextlib.contextmanager
    def connect(self):
        """Nothing to start: the chunks run here."""
        yield self

    def run(self, configs, planner: ChunkPlanner, *, record: int, names: tuple[str, ...],
            on_result: Callable[[ChunkOutput], None], stop: StopRequest) -> None:
        """Run the planner's chunks in order, handing each `ChunkOutput` to `on_result`, until
        the planner is done or `stop` is set."""
        while not stop:
            chunk = planner.next()
            if chunk is None:
                return
            lo, hi = chunk
            on_result(run_chunk(configs[lo:hi], lo, record=record, names=names))


_SCHEMES = ("tcp", "tls", "ucx", "ws", "wss", "inproc")


def check_scheduler(address) -> str:
    """`address` if it names a Dask scheduler as ``[scheme://]host:port`` (scheme one of tcp, tls,
    ucx, ws, wss, inproc; port 1..65535), else a one-line CampaignError naming --scheduler."""
    from urllib.parse import urlsplit

    hint = "give its address as tcp://HOST:PORT, e.g. tcp://10.0.0.5:8786"
    if not isinstance(address, str):
        raise CampaignError(f"--scheduler must be a string, got {type(address).__name__}; {hint}")
    if not address.strip():
        raise CampaignError(f"--scheduler {address!r} is empty; {hint}")
    text = address.strip()
    parts = urlsplit(text if "://" in text else f"tcp://{text}")
    try:
        port = parts.port
    except ValueError:
        port = None
    if (parts.scheme not in _SCHEMES or not parts.hostname or port is None or not 1 <= port <= 65535
            or parts.path not in ("", "/") or parts.query or parts.fragment or " " in text):
        raise CampaignError(f"--scheduler {address[:80]!r} is not a scheduler address (scheme "
                            f"{'/'.join(_SCHEMES)}, a host and a port in [1, 65535]); {hint}")
    return text


class DaskEngine:
    """Chunks run as Dask tasks: on a new `distributed.LocalCluster` of `workers` processes with
    one thread each, or on the existing cluster at `scheduler` (e.g. "tcp://10.0.0.5:8786").

    Workers return a chunk's columns (`run_chunk`, one numba thread per task); only this
    process writes parts, so a lost worker loses nothing stored (Dask reruns its task, and an
    interrupted campaign recomputes it on resume). Up to two tasks per worker are in flight."""

    name = "dask"
    target_s = 2 * TARGET_CHUNK_S  # one thread per task: chunks can be longer, a stop cancels them

    def __init__(self, *, workers: int | None = None, scheduler: str | None = None):
        if workers is not None and scheduler is not None:
            raise CampaignError("--workers starts a local cluster and --scheduler names an existing "
                                "one; give one of them")
        if workers is not None:
            workers = check_int_range("workers", workers, 1, 1024)
        self.workers = workers
        self.scheduler = None if scheduler is None else check_scheduler(scheduler)
        self._client_now = None

    @contextlib.contextmanager
    def connect(self):
        """Start the local cluster or connect to --scheduler (CampaignError if it cannot be
        reached); `run` needs it, and it closes what it started at the end."""
        with self._client() as client:
            self._client_now = client
            try:
                yield self
            finally:
                self._client_now = None

    @contextlib.contextmanager
    def _client(self):
        import logging

        from distributed import Client, LocalCluster
        if self.scheduler is not None:
            try:
                client = Client(self.scheduler, timeout="10s")
            except (OSError, TimeoutError) as exc:
                raise CampaignError(f"--scheduler {self.scheduler!r}: cannot connect ({exc}); start it "
                                    "with `dask scheduler` and give its tcp:// address") from None
            try:
                client.wait_for_workers(1, timeout=60)
                yield client
            finally:
                client.close()
            return
        n = self.workers or max(1, os.cpu_count() or 1)
        # Workers ignore SIGINT (inherited across spawn), so Ctrl-C in a terminal reaches only
        # this process, which stops the campaign cleanly and then shuts the cluster down.
        old = signal.signal(signal.SIGINT, signal.SIG_IGN) if threading.current_thread() is threading.main_thread() else None
        try:
            cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                   dashboard_address=None, silence_logs=logging.CRITICAL)
        finally:
            if old is not None:
                signal.signal(signal.SIGINT, old)
        try:
            client = Client(cluster)
            try:
                yield client
            finally:
                client.close()
        finally:
            cluster.close()

    def run(self, configs, planner: ChunkPlanner, *, record: int, names: tuple[str, ...],
            on_result: Callable[[ChunkOutput], None], stop: StopRequest) -> None:
        """Submit the planner's chunks as tasks (two per worker in flight) and hand each
        finished `ChunkOutput` to `on_result` here, until done or `stop`; a failed task raises
        EngineError and cancels the others. Needs an open `connect()`."""
        from distributed import wait

        client = self._client_now
        if client is None:
            raise RuntimeError("DaskEngine.run needs an open connection: use `with engine.connect():`")
        n_workers = max(1, len(client.scheduler_info().get("workers", {})))
        in_flight: dict = {}

        def submit() -> bool:
            chunk = planner.next()
            if chunk is None:
                return False
            lo, hi = chunk
            fut = client.submit(run_chunk, configs[lo:hi], lo, record=record, names=names,
                                threads=1, pure=False, key=f"ismc-chunk-{lo}-{hi}-{os.getpid()}-{time.time_ns()}")
            in_flight[fut] = (lo, hi)
            return True

        while len(in_flight) < 2 * n_workers and submit():
            pass
        while in_flight and not stop:
            try:
                done, _ = wait(list(in_flight), timeout=0.2, return_when="FIRST_COMPLETED")
            except TimeoutError:
                continue
            for fut in done:
                lo, hi = in_flight.pop(fut)
                try:
                    out = fut.result()
                except Exception as exc:
                    for other in in_flight:
                        other.cancel()
                    raise EngineError(f"the Dask task of runs [{lo}, {hi}) failed ({type(exc).__name__}: "
                                      f"{exc})") from None
                on_result(out)
                if not stop:
                    submit()
        for fut in in_flight:
            fut.cancel()


# --------------------------------------------------------------------------- execute

@dataclass(frozen=True)
class CampaignOutcome:
    """How `execute` ended: `stored` runs of `runs` are in `out` (`computed` of them now);
    `stopped_by` the signal name ("SIGINT", "SIGTERM") or None when the campaign is complete;
    `exit_code` 0, 130 or 143; `per_run_s` the last measured wall time per run [s]; `wall_s`."""

    out: Path
    runs: int
    stored: int
    computed: int
    stopped_by: str | None
    exit_code: int
    per_run_s: float | None
    wall_s: float
    parts: int               # Parquet parts in `out` after the run

    @property
    def complete(self) -> bool:
        """Every run of the campaign is stored."""
        return self.stored == self.runs


def _manifest(plan: CampaignPlan, base, sessions: list, state: str, extra: Mapping | None = None) -> dict:
    import ismc
    from ismc.experiments.parameters import describe
    from ismc.simulation.metrics import METRIC_NAMES

    spec = plan.spec
    expect = _expectation(spec)
    described = {k: describe(base, k) for k in spec.ranges}
    m = {
        "format": FORMAT_NAME, "format_version": FORMAT_VERSION, "fingerprint": spec.fingerprint,
        "state": state, "ismc_version": ismc.__version__, "spec": spec.to_dict(),
        "columns": list(expect.columns),
        "parameters": {k: {"unit": p.unit, "doc": p.doc} for k, p in described.items()},
        "metric_names": list(METRIC_NAMES),
        "record_columns": list(expect.record_columns),
        "n_samples": base.n_samples, "ts": base.ts, "end_time": base.end_time,
        "sessions": sessions,
    }
    m.update(extra or {})
    return m


def _expectation(spec: CampaignSpec) -> ds.Expectation:
    """What every part of the campaign `spec` must be (see `ismc.io.dataset.verify`)."""
    from ismc.simulation.metrics import METRIC_NAMES

    return ds.Expectation(fingerprint=spec.fingerprint, rows=spec.runs,
                          columns=("run", "seed", *spec.ranges, *METRIC_NAMES, "status", "samples_done"),
                          record_rows=spec.record,
                          record_columns=("run", "k", *RECORD_COLUMNS) if spec.record else ())


def _prepare_directory(plan: CampaignPlan, base, lock, echo) -> tuple[list, list]:
    """Create / clear the directory, clean stale temporaries, set aside every file that is not
    one of this campaign's verified parts (orphan side parts included: their chunk never
    landed, it is recomputed); returns (the sessions recorded so far, the accepted parts).
    Called with the lock held."""
    out = plan.out
    if plan.fresh:
        if ds.directory_state(out) in ("foreign", "dataset"):
            ds.clear_directory(out)
        ds.remove_stale_temporaries(out)
        sessions: list = []
        ds.write_manifest(out, _manifest(plan, base, sessions, "running"))
        return sessions, []
    ds.remove_stale_temporaries(out)
    manifest = ds.check_manifest(ds.read_manifest(out), out)
    verified = ds.verify(out, _expectation(plan.spec), quarantine=True, lock=False)
    if verified.set_aside and echo is not None:
        echo(verified.line())
    return list(manifest.get("sessions", [])), verified.parts


def execute(plan: CampaignPlan, *, engine: LocalEngine | DaskEngine | None = None,
            progress: bool | Callable[[int], object] = False, stop: StopRequest | None = None,
            echo: Callable[[str], object] | None = None) -> CampaignOutcome:
    """Compute the runs of `plan` not stored yet and store each chunk as it finishes.

    engine: LocalEngine() (default) or DaskEngine(...); progress: True for a tqdm bar on stderr
    (runs per second, time left) or a callback taking the number of runs just stored; stop: a
    StopRequest (see `stop_signals`) checked between chunks; echo: where notes go (a changed
    ismc version on resume). Holds the directory's lock throughout."""
    import ismc
    from ismc.experiments.parameters import draw_configs
    from ismc.simulation import layout as L

    engine = engine or LocalEngine()
    stop = stop if stop is not None else StopRequest()
    spec, out = plan.spec, plan.out
    t0 = time.perf_counter()
    base = spec.base_config()
    with contextlib.ExitStack() as stack:
        stack.enter_context(engine.connect())  # a cluster that cannot be reached: before any write
        try:
            out.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise CampaignError(f"cannot create --out {str(out)!r}: {exc.strerror}") from None
        lock = stack.enter_context(ds.DirectoryLock(out))
        sessions, parts = _prepare_directory(plan, base, lock, echo)
        old_version = (ds.read_manifest(out) or {}).get("ismc_version")
        if echo is not None and old_version not in (None, ismc.__version__):
            echo(f"note: the stored runs were made by ismc {old_version}, this is {ismc.__version__}")
        written = list(parts)
        gaps = ds.missing_ranges(parts, spec.runs)
        stored = ds.rows_stored(parts)
        computed = 0
        record_row = (base.n_samples + 1) * L.N_REC * 8
        hint = next((x.get("per_run_s") for x in reversed(sessions)
                     if x.get("engine") == engine.name and x.get("per_run_s")), None)
        planner = ChunkPlanner(gaps, size=spec.chunk_size, target_s=engine.target_s,
                               record=spec.record, record_row_bytes=record_row, per_run_hint=hint)
        bar, callback = None, None
        if progress is True:
            from tqdm import tqdm
            bar = tqdm(total=spec.runs, initial=stored, unit="run", file=sys.stderr,
                       desc=spec.labels.get("prog", "campaign"), dynamic_ncols=True)
            callback = bar.update
        elif callable(progress):
            callback = progress
        session = {"started": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "engine": engine.name,
                   "ismc_version": ismc.__version__, "stored_before": stored}

        def on_result(res: ChunkOutput) -> None:
            nonlocal stored, computed
            meta = {"fingerprint": spec.fingerprint, "wall_s": res.wall_s, "engine": engine.name,
                    "host": res.host, "pid": res.pid, "ismc_version": res.ismc_version}
            if res.records is not None:
                ds.write_part(out / ds.RECORDS_DIR, res.lo, res.hi, res.records, metadata=meta,
                              check_rows=False)
            written.append(ds.Part(res.lo, res.hi, ds.write_part(out, res.lo, res.hi, res.columns, metadata=meta)))
            planner.measured(res.hi - res.lo, res.wall_s)
            stored += res.hi - res.lo
            computed += res.hi - res.lo
            if callback is not None:
                callback(res.hi - res.lo)

        try:
            if gaps:
                configs = draw_configs(base, spec.ranges, spec.runs, spec.seed)
                engine.run(configs, planner, record=spec.record, names=tuple(spec.ranges),
                           on_result=on_result, stop=stop)
        finally:
            if bar is not None:
                bar.close()
            wall = time.perf_counter() - t0
            session.update({"computed": computed, "wall_s": wall, "per_run_s": planner.per_run_s,
                            "stopped_by": stop.name or None})
            sessions.append(session)
            complete = stored == spec.runs
            extra = {}
            if complete:
                status = np.concatenate([ds.read_parts([p], columns=["status"]).column("status")
                                         .to_numpy(zero_copy_only=False) for p in written])
                extra["status_counts"] = {s: int(np.count_nonzero(status == s))
                                          for s in STATUS_CODES}
            ds.write_manifest(out, _manifest(plan, base, sessions, "complete" if complete else "partial", extra))
        n_parts = len(written)
    return CampaignOutcome(out=out, runs=spec.runs, stored=stored, computed=computed,
                           stopped_by=stop.name or None, exit_code=stop.exit_code if stop else 0,
                           per_run_s=planner.per_run_s, wall_s=wall, parts=n_parts)


def read_campaign(out: str | os.PathLike, *, echo: Callable[[str], object] | None = None):
    """(manifest dict, pyarrow.Table of the runs in run order) of a campaign directory: only
    its verified parts (`ismc.io.dataset.read`; what is not the campaign's is set aside and
    reported to `echo`)."""
    manifest = ds.read_manifest(out)
    if manifest is None or manifest.get("format") != FORMAT_NAME:
        raise CampaignError(f"{str(out)!r} is not an ismc campaign (no {ds.MANIFEST_FILE})")
    ds.check_manifest(manifest, out)
    return manifest, ds.read(out, echo=echo)
