"""The open kernel: laws come from the registry, layouts from one table, one compiled kernel per
combination of law and plant layers, and every caller (simulate, simulate_batch, the step API,
the CLI, config serialization) reads the same registry."""
from __future__ import annotations

import dataclasses
import importlib
import subprocess
import sys

import numpy as np
import pytest

from ismc.control import registry
from ismc.control.laws.base import COMMON_FIELDS
from ismc.experiments.scenarios import paper_experiment
from ismc.simulation import layout as L
from ismc.simulation.batch import simulate_batch
from ismc.simulation.config import SimulationConfig
from ismc.simulation.kernel import specialize
from ismc.simulation.packing import controller_dtype, kernel_key, plant_dtype
from ismc.simulation.simulate import simulate

LAWS = registry.law_names()


def test_every_law_module_follows_the_protocol():
    for path in registry.LAW_MODULES:
        mod = importlib.import_module(path)
        assert dataclasses.is_dataclass(mod.Params) and mod.Params.__dataclass_params__.frozen, path
        assert hasattr(mod.State, "_fields") and len(mod.State._fields) >= 1, path
        for fn in ("init", "update", "commit"):
            assert hasattr(getattr(mod, fn), "py_func"), f"{path}.{fn} must be a compiled function"
        assert mod.NAMES and all(isinstance(mod.NAMES[n](), mod.Params) for n in mod.NAMES), path
        assert mod.__doc__ and len(mod.__doc__) > 200, f"{path} must document its equations"
        assert registry.output_of(mod) in registry.OUTPUTS, path
        assert set(registry.commands_of(mod)) <= set(registry.COMMANDS) and registry.commands_of(mod), path


def _scenario(name: str) -> str:
    """koala-lab, or koala-speed for a law that runs only on speed robots (its COMMANDS)."""
    return "koala-lab" if "torque" in registry.commands(name) else "koala-speed"


@pytest.mark.parametrize("name", LAWS)
def test_every_registered_law_runs_everywhere_and_round_trips(name):
    """simulate, a batch of it and the config's dict round trip: the same run, bit for bit."""
    cfg = paper_experiment(name, _scenario(name), t_end=4.0)
    assert cfg.controller.name == name
    r = simulate(cfg)
    assert r.status == "ok" and np.all(np.isfinite(r.error))
    b = simulate_batch([cfg, cfg.replace(seed=3)], record=[0])
    assert np.array_equal(b.records(0).record, r.record, equal_nan=True)
    back = SimulationConfig.from_dict(cfg.to_dict())
    assert back == cfg
    assert np.array_equal(simulate(back).record, r.record, equal_nan=True)


def test_the_cli_offers_exactly_the_registered_laws():
    out = subprocess.run([sys.executable, "-m", "ismc.cli", "simulate", "--controller", "nope"],
                         capture_output=True, text=True)
    assert out.returncode == 2
    assert all(n in out.stderr for n in LAWS), out.stderr
    assert len(out.stderr.strip().splitlines()) == 1


def test_controller_records_start_with_the_common_fields_then_the_laws_own():
    for name in LAWS:
        dt = controller_dtype(paper_experiment(name, _scenario(name)).controller)
        assert dt.names[:len(COMMON_FIELDS)] == COMMON_FIELDS
        assert len(set(dt.names)) == len(dt.names)


def test_layouts_are_one_table():
    assert L.RECORD.width == L.N_REC and len(L.RECORD.columns()) == L.N_REC
    assert len(set(L.RECORD.columns())) == L.N_REC
    assert L.RECORD.columns()[L.RECORD.slice("state")] == L.STATE_NAMES
    assert L.RECORD.index("cmd_l") == L.R_CMD + 1 and L.RECORD.index("saturated") == L.R_SAT
    assert L.INFO.width == L.N_INFO and L.INFO.columns()[:2] == ("e1", "e2")
    # the plant record's fields are the layers' dataclass fields, prefixed by the part's name
    from ismc.models.plant import PARTS
    names = set(plant_dtype().names)
    for part, cls in PARTS:
        for f in dataclasses.fields(cls):
            if isinstance(getattr(cls(), f.name), (float, int, bool)):
                assert f"{part}_{f.name}" in names, (part, f.name)


def test_a_switched_off_layer_is_not_in_its_kernel():
    """The ideal plant's kernel has every layer switch off (numba folds the constants and drops
    the code); koala-lab's has the layers it uses."""
    ideal = kernel_key(paper_experiment("ismc", "ideal"))
    lab = kernel_key(paper_experiment("ismc", "koala-lab"))
    assert not any((ideal.has_lag, ideal.has_envelope, ideal.has_friction, ideal.encoders, ideal.noisy,
                    ideal.delay, ideal.latency)) and ideal.dist_kind == 0 and ideal.speed_mode == 0
    assert lab.has_lag and lab.has_friction and lab.encoders and lab.latency and not lab.noisy
    src = specialize.source(ideal)
    assert "HAS_FRICTION = False" in src and "LATENCY = False" in src
    assert "from ismc.control.laws.ismc import" in src
    # each template appears once, with its specialization block removed
    assert src.count("# --- specialization") == 0
    assert specialize.kernel(ideal) is specialize.kernel(ideal)


def test_generated_kernels_are_named_by_their_text(tmp_path, monkeypatch):
    key = kernel_key(paper_experiment("pid", "ideal"))
    text = specialize.source(key)
    other = specialize.source(key._replace(has_friction=True))
    assert text != other
    assert specialize._source_hash() in text
