"""Run at the start of every Python process whose PYTHONPATH puts mutation/site first: the map's
run does (`covmap._record`), so a mapped test's child processes (the CLI run in a subprocess, a
campaign's workers) record their lines and compiled calls under the test's id
(`recorder.start_child`). Outside the map's run ($ISMC_MAP_OUT unset) it does nothing."""
import os

if os.environ.get("ISMC_MAP_OUT") and os.environ.get("ISMC_MAP_TEST"):
    import recorder

    recorder.start_child()
