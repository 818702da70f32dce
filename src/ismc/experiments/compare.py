"""`ismc compare`: several laws on the same Monte Carlo campaign, plus each law's nominal and
koala-lab runs, as one table, `compare.json` and a self-contained `compare.html`.

    spec = CompareSpec()                       # every registered law, the judging campaign
    result = run_comparison(spec)              # a JSON-able dict (see `run_comparison`)
    print(format_table(result))
    write_outputs(result, "out/compare")       # compare.json, compare.html

The default campaign is the one issue 8 judges the laws on: koala-lab, the paper's eight from
q(0) = (0, 0, 0) for 80 s, mass uniform in 2.52-5.04 kg, Coulomb friction 0-0.1 N m per wheel,
torque lag 0-50 ms, command latency 0-20 ms, 1000 runs, seed 11. Every law gets the very same
draws: `draw_configs` is called with the same ranges, runs and seed on each law's base config,
and the draws and run seeds depend only on (ranges, runs, seed), never on the law (the json
keeps each law's parameter columns so that can be checked). A law's campaign, its nominal run
("ideal" plant) and its koala-lab run go to `simulate_batch` together: one compiled call per
kernel key.

Table columns, for a campaign row over its runs and for a single run its own values:
p50 / p95 / max of max_error_after_transient_m (a run that did not end "ok" counts as an
infinite error: a diverged run is not a small one), the number of runs whose status is not "ok",
and the medians of torque_total_variation [N m], energy_j [J] and peak_torque_nm [N m].
The after-transient window starts at `transient_s` (40 s by default, half the run when the
run is shorter so that short test campaigns still have a window).
"""
from __future__ import annotations

import math
import os
import tempfile
import time
import warnings
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numba.core.errors import NumbaExperimentalFeatureWarning

from ismc.control import registry
from ismc.errors import ParameterError, check_choice, check_int_range, check_positive
from ismc.simulation.metrics import DEFAULT_TRANSIENT_S, check_window, default_transient

__all__ = ["JUDGING_RANGES", "CompareSpec", "run_comparison", "format_table", "write_outputs",
           "check_out_dir", "quantile"]

#: The campaign of issue 8 that judges the laws (koala-lab otherwise).
JUDGING_RANGES: Mapping[str, tuple[float, float]] = {
    "mass": (2.52, 5.04), "coulomb": (0.0, 0.1), "lag": (0.0, 0.05), "command_latency": (0.0, 0.02)}
JUDGING_RUNS = 1000
JUDGING_SEED = 11
ERROR = "max_error_after_transient_m"
MEDIANS = ("torque_total_variation", "energy_j", "peak_torque_nm")
#: The per-run columns kept in compare.json for each law.
RUN_COLUMNS = (ERROR, "max_error_m") + MEDIANS
KINDS = ("campaign", "nominal", "koala-lab")


def _default_laws() -> tuple[str, ...]:
    """Every registered law that drives the torque-commanded koala-lab (the velocity-level laws
    need a speed robot: compare them on koala-speed, docs/koala-lab.md)."""
    return tuple(n for n in registry.law_names() if "torque" in registry.commands(n))


def _default_ranges() -> tuple[tuple[str, float, float], ...]:
    return tuple((n, lo, hi) for n, (lo, hi) in JUDGING_RANGES.items())


@dataclass(frozen=True, kw_only=True)
class CompareSpec:
    """What a comparison runs. laws: registry names (default every registered law, in registry
    order); ranges: ((name, lo, hi), ...) uniform draws (`ismc.experiments.parameters`; use
    `from_mapping` to give a dict); runs; seed; scenario: the campaign's base plant; t_end [s]:
    run length, a whole number of Ts; transient_s [s]: start of the after-transient window
    (None: 40 s, or t_end / 2 when the run is not longer than 40 s). Checked at construction:
    every law exists, every range is valid for every law's base config."""

    laws: tuple[str, ...] = field(default_factory=_default_laws)
    ranges: tuple[tuple[str, float, float], ...] = field(default_factory=_default_ranges)
    runs: int = JUDGING_RUNS
    seed: int = JUDGING_SEED
    scenario: str = "koala-lab"
    t_end: float = 80.0
    transient_s: float | None = None

    @classmethod
    def from_mapping(cls, ranges: Mapping[str, tuple[float, float]], **kwargs) -> "CompareSpec":
        """The spec of `ranges` ({parameter name: (lo, hi)} in the parameter's SI unit, as
        `ismc batch --vary`) and the other fields as keywords; a bad name or range raises
        ParameterError."""
        if not isinstance(ranges, Mapping):
            raise ParameterError(f"ranges must be a dict {{name: (lo, hi)}}, got {type(ranges).__name__}")
        try:
            items = tuple((str(n), *(float(x) for x in rng)) for n, rng in ranges.items())
        except (TypeError, ValueError):
            raise ParameterError(f"ranges must map names to pairs (lo, hi) of numbers, got {dict(ranges)!r}") from None
        return cls(ranges=items, **kwargs)

    def __post_init__(self):
        from ismc.experiments.parameters import ParameterSpace
        from ismc.experiments.scenarios import SCENARIOS

        if isinstance(self.laws, str) or not self.laws:
            raise ParameterError(f"laws must be a non-empty tuple of law names, got {self.laws!r}")
        for name in self.laws:
            registry.module_named(name)
        if len(set(self.laws)) != len(self.laws):
            raise ParameterError(f"laws must not repeat a name, got {', '.join(self.laws)}")
        object.__setattr__(self, "laws", tuple(self.laws))
        check_int_range("runs", self.runs, 1, 10**7)
        check_int_range("seed", self.seed, 0, 2**63 - 1)
        check_choice("scenario", self.scenario, tuple(SCENARIOS))
        check_positive("t_end", self.t_end)
        if self.transient_s is not None:
            check_positive("transient_s", self.transient_s)
            check_window(self.transient_s, float(self.t_end))
        ranges = tuple(tuple(r) for r in self.ranges)
        if any(len(r) != 3 for r in ranges):
            raise ParameterError(f"ranges must be ((name, lo, hi), ...), got {self.ranges!r}")
        object.__setattr__(self, "ranges", ranges)
        space = ParameterSpace(self.range_dict)
        for name in self.laws:  # every law must accept every range (a law.FIELD may exist in one only)
            space.check(self.base_config(name))

    @property
    def range_dict(self) -> dict[str, tuple[float, float]]:
        """The varied ranges as {parameter name: (lo, hi)} (SI units)."""
        return {n: (float(lo), float(hi)) for n, lo, hi in self.ranges}

    @property
    def window_start(self) -> float:
        """The after-transient window's start [s]."""
        if self.transient_s is not None:
            return float(self.transient_s)
        return default_transient(self.t_end)

    def base_config(self, law: str, scenario: str | None = None):
        """The paper's experiment for `law` on `scenario` (default the campaign's), this spec's
        length and window."""
        from ismc.experiments.scenarios import paper_experiment
        return paper_experiment(law, scenario or self.scenario, t_end=self.t_end,
                                transient_s=self.window_start)

    def to_dict(self) -> dict:
        """The spec as plain data (JSON-ready; compare.json's ``spec``)."""
        return {"laws": list(self.laws), "ranges": {n: [lo, hi] for n, lo, hi in self.ranges},
                "runs": self.runs, "seed": self.seed, "scenario": self.scenario, "t_end": self.t_end,
                "transient_s": self.window_start}


def quantile(values: np.ndarray, q: float) -> float:
    """The q-th percentile (linear between order statistics, numpy's default) of values that may
    hold +inf: a quantile that falls on or next to an infinite value is infinite (numpy's
    interpolation would give NaN between two infinities)."""
    v = np.sort(np.asarray(values, dtype=float))
    if v.size == 0:
        return math.nan
    pos = q / 100.0 * (v.size - 1)
    lo = int(math.floor(pos))
    hi = min(lo + 1, v.size - 1)
    frac = pos - lo
    if frac == 0.0 or v[hi] == v[lo]:  # on an order statistic: no interpolation (0 * inf is NaN)
        return float(v[lo])
    if math.isinf(v[hi]):
        return math.inf
    return float(v[lo] + frac * (v[hi] - v[lo]))


def _row(law: str, kind: str, metrics: dict[str, np.ndarray], status: np.ndarray) -> dict:
    bad = status != "ok"
    err = np.where(bad, np.inf, metrics[ERROR])
    row = {"law": law, "kind": kind, "runs": int(status.size),
           "error_p50_m": quantile(err, 50), "error_p95_m": quantile(err, 95),
           "error_max_m": float(np.max(err)), "diverged": int(np.count_nonzero(bad))}
    for name in MEDIANS:
        x = metrics[name]
        x = x[np.isfinite(x)]
        row[name] = float(np.median(x)) if x.size else math.nan
    return row


def run_comparison(spec: CompareSpec, *, progress: Callable[[str], object] | None = None,
                   command: str | None = None) -> dict:
    """Run `spec`; returns the comparison as a JSON-able dict:

    - ``spec``: `CompareSpec.to_dict` plus the reference and Ts; ``provenance``: ismc version,
      git commit, package versions, command (`ismc.report.provenance`);
    - ``rows``: per law, its campaign row, then per law its nominal row, then its koala-lab row
      (keys: law, kind, runs, error_p50_m, error_p95_m, error_max_m, diverged and the medians
      of MEDIANS);
    - ``runs``: per law the campaign's per-run columns (RUN_COLUMNS, status, seed and the value
      of every varied parameter), in run order;
    - ``wall_s``: per law and in total, seconds of wall time (simulation included); ``cpu_s``
      the process's CPU time; ``machine``: CPU count and the 1-minute load average at the start."""
    from ismc.experiments.parameters import draw_configs, parameter_value
    from ismc.report.provenance import provenance
    from ismc.simulation.ahead import precompile
    from ismc.simulation.batch import simulate_batch

    if not isinstance(spec, CompareSpec):
        raise ParameterError(f"spec must be a CompareSpec, got {type(spec).__name__}")
    t_start = time.perf_counter()
    cpu_start = time.process_time()  # all threads of this process: the numba workers' time too
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else math.nan
    by_kind: dict[str, list[dict]] = {k: [] for k in KINDS}
    runs: dict[str, dict] = {}
    walls: dict[str, float] = {}
    names = [n for n, _, _ in spec.ranges]
    drawn = {law: (draw_configs(spec.base_config(law), spec.range_dict, spec.runs, spec.seed),
                   [spec.base_config(law, "ideal"), spec.base_config(law, "koala-lab")]) for law in spec.laws}
    # on a cold cache compiling the laws' kernels is most of the time: all cores compile at once
    compiled = precompile([c for configs, singles in drawn.values() for c in configs + singles])
    if progress is not None and compiled:
        progress(f"compiled {compiled} kernels in {time.perf_counter() - t_start:.1f} s")
    for law in spec.laws:
        t0 = time.perf_counter()
        configs, singles = drawn[law]
        with warnings.catch_warnings():
            # numba notes, once per process, that one law's controller record is a "subtype" of
            # another's (they share the leading COMMON_FIELDS); harmless, and noise in a table
            warnings.simplefilter("ignore", NumbaExperimentalFeatureWarning)
            batch = simulate_batch(configs + singles)
        n = spec.runs
        cols = {name: batch.metric(name) for name in RUN_COLUMNS}
        status = np.asarray(batch.status)
        by_kind["campaign"].append(_row(law, "campaign", {k: v[:n] for k, v in cols.items()}, status[:n]))
        for j, kind in enumerate(KINDS[1:]):
            i = n + j
            by_kind[kind].append(_row(law, kind, {k: v[i:i + 1] for k, v in cols.items()}, status[i:i + 1]))
        runs[law] = {"seed": [c.seed for c in configs], "status": status[:n].tolist(),
                     **{k: v[:n].tolist() for k, v in cols.items()},
                     "parameters": {p: [parameter_value(c, p) for c in configs] for p in names}}
        walls[law] = time.perf_counter() - t0
        if progress is not None:
            progress(f"{law}: {n} campaign runs + nominal + koala-lab in {walls[law]:.1f} s")
    base = spec.base_config(spec.laws[0])
    return {
        "format": "ismc-compare", "format_version": 1,
        "spec": {**spec.to_dict(), "reference": base.reference.name, "ts": base.ts},
        "provenance": provenance(command=command),
        "error_metric": ERROR,
        "rows": by_kind["campaign"] + by_kind["nominal"] + by_kind["koala-lab"],
        "runs": runs,
        "wall_s": {"total": time.perf_counter() - t_start, **walls},
        # the wall time depends on what else runs: the CPU time and the load say how much
        "cpu_s": time.process_time() - cpu_start,
        "machine": {"cpus": os.cpu_count(), "load_average_1min_at_start": load},
    }


# --------------------------------------------------------------------------- output

def _fmt(x: float, scale: float = 1.0, spec: str = ".3g") -> str:
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "n/a"
    if math.isinf(x):
        return "inf"
    return format(x * scale, spec)


def table_rows(result: dict) -> tuple[tuple[str, ...], list[tuple[str, ...]]]:
    """(header, rows) of the comparison table as text cells (errors in cm)."""
    header = ("law", "rows", "err p50 [cm]", "p95 [cm]", "max [cm]", "not ok", "TV [N m]",
              "energy [J]", "peak [N m]")
    out = []
    for r in result["rows"]:
        rows = f"campaign ({r['runs']})" if r["kind"] == "campaign" else r["kind"]
        out.append((r["law"], rows, _fmt(r["error_p50_m"], 100, ".2f"), _fmt(r["error_p95_m"], 100, ".2f"),
                    _fmt(r["error_max_m"], 100, ".2f"), str(r["diverged"]),
                    _fmt(r["torque_total_variation"], 1, ".3g"), _fmt(r["energy_j"], 1, ".3g"),
                    _fmt(r["peak_torque_nm"], 1, ".3g")))
    return header, out


def format_table(result: dict) -> str:
    """The comparison as a plain-text table (campaign rows: medians of TV, energy, peak)."""
    header, rows = table_rows(result)
    widths = [max(len(c) for c in col) for col in zip(header, *rows)]
    lines = ["  ".join(c.ljust(w) if i < 2 else c.rjust(w) for i, (c, w) in enumerate(zip(r, widths)))
             for r in (header, *rows)]
    spec = result["spec"]
    varied = ", ".join(f"{n} {lo:g}:{hi:g}" for n, (lo, hi) in spec["ranges"].items()) or "nothing"
    head = (f"{len(spec['laws'])} laws x {spec['runs']} runs on {spec['scenario']} ({spec['reference']}, "
            f"{spec['t_end']:g} s, window t >= {spec['transient_s']:g} s), seed {spec['seed']}, varied: "
            f"{varied}; {result['wall_s']['total']:.1f} s wall, {result['cpu_s']:.1f} s CPU")
    return "\n".join([head, *lines])


def _json_safe(v):
    if isinstance(v, float):
        if math.isnan(v):
            return None
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return v
    if isinstance(v, dict):
        return {k: _json_safe(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_json_safe(x) for x in v]
    return v


def check_out_dir(out: str | os.PathLike, *, create: bool = True) -> Path:
    """Create `out` if needed and check a file can be written there, before any work; a
    one-line ParameterError otherwise. create=False (``--check``): only the checks of
    `ismc.resources.check_output_dir`, which probes the nearest existing parent, nothing created."""
    from ismc.resources import check_output_dir

    p = check_output_dir("--out", out)
    if not create:
        return p
    try:
        p.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(dir=p, prefix=".ismc-compare-probe-")
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise ParameterError(f"--out {str(p)!r} is not a writable directory: "
                             f"{exc.strerror or exc}") from None
    return p


def write_outputs(result: dict, out: str | os.PathLike) -> dict[str, Path]:
    """Write ``compare.json`` (NaN as null, inf as "inf") and ``compare.html`` into `out`.

    Both are rendered first; the page is written before the JSON and an earlier JSON is
    removed before the page, so a stop in between never leaves a compare.json without the
    compare.html of the same comparison."""
    import json

    from ismc.io.store import write_bytes_atomic
    from ismc.report.compare import render_compare_html

    p = check_out_dir(out)
    import contextlib

    text = json.dumps(_json_safe(result), indent=1, allow_nan=False)
    html = render_compare_html(result).encode("utf-8")
    with contextlib.suppress(FileNotFoundError):
        (p / "compare.json").unlink()
    html_path = write_bytes_atomic(p / "compare.html", html)
    json_path = write_bytes_atomic(p / "compare.json", (text + "\n").encode("utf-8"))
    return {"json": json_path, "html": html_path}
