"""The mypyc-compiled build of the tick (brdct compile, BRDCT_COMPILED=1; docs/speed_notes.md).

Two claims: a compiled build computes exactly what the pure-Python sources compute (every
recorded value of the eight in-process experiment runs, and a two-process bench whose firmware
process runs compiled), and a build that does not match the sources is refused with a message
naming what differs, never run and never replaced by pure Python behind the user's back.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from brdct_common import build_mode

REPO = Path(__file__).resolve().parents[1]


def _fake_build(d: Path, *, sources=None, interpreter=None, modules=(), touch=()) -> Path:
    """A build directory with a manifest (and empty stand-ins for extension modules)."""
    for pkg in build_mode.COMPILED_PACKAGES:
        (d / pkg).mkdir(parents=True)
    manifest = {"format": build_mode.MANIFEST_FORMAT,
                "interpreter": interpreter or build_mode.interpreter_tag(),
                "mypy": "test", "built_utc": "-", "modules": list(modules),
                "sources": build_mode.source_digests() if sources is None else sources}
    (d / build_mode.MANIFEST_NAME).write_text(json.dumps(manifest))
    for m in touch:
        pkg, _, mod = m.partition(".")
        (d / pkg / f"{mod}{build_mode.extension_suffix()}").write_bytes(b"")
    return d


def test_pure_python_unless_asked():
    path = ["/src/firmware_py"]
    assert build_mode.select(path, "firmware_py", {}) == "pure"
    assert build_mode.select(path, "firmware_py", {"BRDCT_COMPILED": "0"}) == "pure"
    assert path == ["/src/firmware_py"]


def test_a_bad_switch_value_is_named():
    with pytest.raises(ImportError, match=r"BRDCT_COMPILED='yes': expected 1"):
        build_mode.select([], "firmware_py", {"BRDCT_COMPILED": "yes"})


def test_a_missing_build_says_how_to_build(tmp_path):
    env = {"BRDCT_COMPILED": "1", "BRDCT_COMPILED_DIR": str(tmp_path / "none")}
    with pytest.raises(build_mode.CompiledBuildError, match=r"does not exist .*run `brdct compile`"):
        build_mode.select([], "firmware_py", env)


def test_a_stale_build_names_the_changed_new_and_removed_sources(tmp_path):
    now = build_mode.source_digests()
    built = dict(now)
    built["firmware_py/phases.py"] = "0" * 64            # edited since the build
    del built["firmware_py/slip_guard.py"]               # added since
    built["firmware_py/gone.py"] = "1" * 64              # deleted since
    d = _fake_build(tmp_path / "b", sources=built)
    with pytest.raises(build_mode.CompiledBuildError) as e:
        build_mode.check_build(d)
    msg = str(e.value)
    assert "stale" in msg and "changed: firmware_py/phases.py" in msg
    assert "new: firmware_py/slip_guard.py" in msg and "removed: firmware_py/gone.py" in msg


def test_a_build_for_another_interpreter_is_refused(tmp_path):
    d = _fake_build(tmp_path / "b", interpreter="cpython-39-linux")
    with pytest.raises(build_mode.CompiledBuildError, match="cpython-39-linux"):
        build_mode.check_build(d)


def test_a_build_missing_a_module_names_it(tmp_path):
    d = _fake_build(tmp_path / "b", modules=("firmware_py.phases", "plant_sim.bench"),
                    touch=("firmware_py.phases",))
    with pytest.raises(build_mode.CompiledBuildError, match=r"plant_sim/bench.* for plant_sim\.bench"):
        build_mode.check_build(d)


def test_a_corrupt_manifest_is_refused(tmp_path):
    d = tmp_path / "b"
    d.mkdir()
    (d / build_mode.MANIFEST_NAME).write_text("{not json")
    with pytest.raises(build_mode.CompiledBuildError, match="unreadable"):
        build_mode.check_build(d)


def test_a_matching_build_goes_in_front_of_the_sources(tmp_path, monkeypatch):
    d = _fake_build(tmp_path / "b", modules=("firmware_py.phases",), touch=("firmware_py.phases",))
    monkeypatch.setattr(sys, "path", list(sys.path))
    path = ["/src/firmware_py"]
    mode = build_mode.select(path, "firmware_py", {"BRDCT_COMPILED": "1", "BRDCT_COMPILED_DIR": str(d)})
    assert mode == "compiled"
    assert path == [str(d / "firmware_py"), "/src/firmware_py"]   # extensions first, sources after
    assert sys.path[0] == str(d / build_mode.SHARED_DIR)           # mypyc's shared library only


def test_both_packages_import_from_the_build_without_the_repo_on_sys_path(tmp_path, monkeypatch):
    """The `brdct` console script runs with .venv/bin, not the repository, on sys.path: the
    packages come from the editable install's finder, which the import system asks after the
    path entries. A build directory on sys.path would then make its package directories (no
    __init__.py) namespace packages: `import plant_sim` after firmware_py gave an empty one
    ("cannot import name 'MODE' from 'plant_sim' (unknown location)")."""
    d = _fake_build(tmp_path / "b")
    env = dict(os.environ, BRDCT_COMPILED="1", BRDCT_COMPILED_DIR=str(d))
    code = ("import sys; sys.path[:] = [p for p in sys.path if p not in ('', %r)]; "
            "import firmware_py, plant_sim; print(firmware_py.MODE, plant_sim.MODE, "
            "plant_sim.__file__ is not None)" % str(REPO))
    r = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=env,
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert r.stdout.split() == ["compiled", "compiled", "True"]


def test_the_cli_refuses_a_stale_build_in_one_line(tmp_path):
    """A bench run asked to be compiled with a stale build exits 2 with one line, no traceback."""
    d = _fake_build(tmp_path / "b", sources={"firmware_py/phases.py": "0" * 64})
    env = dict(os.environ, BRDCT_COMPILED="1", BRDCT_COMPILED_DIR=str(d))
    r = subprocess.run([sys.executable, "-m", "tools.cli.brdct", "bench", "upshift-validation",
                        "--out", str(tmp_path / "out")], cwd=REPO, env=env,
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "stale" in lines[0] and "firmware_py/phases.py" in lines[0], r.stderr
    assert not (tmp_path / "out").exists()


def test_a_refused_build_keeps_brdct_common_importable_but_not_its_compiled_modules(tmp_path):
    """brdct_common holds build_mode, so a refused build must not fail `import brdct_common`:
    the CLI needs CompiledBuildError to report it in one line, and `brdct compile` must be able
    to rebuild with BRDCT_COMPILED=1 still set. Its compiled modules (rx_monitor, ...) refuse to
    load instead of loading their sources; its other modules and the stdlib ones load."""
    d = _fake_build(tmp_path / "b", sources={"brdct_common/rx_monitor.py": "0" * 64})
    env = dict(os.environ, BRDCT_COMPILED="1", BRDCT_COMPILED_DIR=str(d))
    compiled = [m for m in build_mode.COMPILED_MODULES if m.startswith("brdct_common.")]
    assert "brdct_common.rx_monitor" in compiled and "brdct_common.build_mode" not in compiled
    code = ("import brdct_common, brdct_common.build_mode as bm, brdct_common.codec, json\n"
            "print(brdct_common.MODE)\n"
            "for name in %r + ['firmware_py', 'plant_sim']:\n"
            "    try:\n"
            "        __import__(name)\n"
            "        print(name, 'loaded')\n"
            "    except bm.CompiledBuildError as e:\n"
            "        print(name, 'refused', 'stale' in str(e) and 'rx_monitor.py' in str(e))\n"
            % compiled)
    r = subprocess.run([sys.executable, "-c", code], cwd=REPO, env=env,
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    lines = r.stdout.splitlines()
    assert lines[0] == "refused"
    assert lines[1:] == [f"{m} refused True" for m in compiled + ["firmware_py", "plant_sim"]]
    r = subprocess.run([sys.executable, "-m", "tools.cli.brdct", "compile", "--check"],
                       cwd=REPO, env=env, capture_output=True, text=True, timeout=60)
    assert r.returncode == 1 and "stale" in r.stderr and "Traceback" not in r.stderr, r.stderr


@pytest.mark.slow
def test_compiled_tick_is_bit_identical_to_pure_python(tmp_path):
    """Build with mypyc, then: the eight in-process runs record identical digests pure and
    compiled, and a two-process bench's firmware process reports it ran compiled."""
    from tools.build import compiled
    if compiled.mypy_version() is None:
        pytest.fail("mypy (the compiled extra) is not installed: run scripts/setup.sh")
    build = tmp_path / "build"
    manifest = compiled.build(build)
    assert manifest["sources"] == build_mode.source_digests()
    assert build_mode.check_build(build)["modules"] == list(build_mode.COMPILED_MODULES)

    ref = tmp_path / "pure.json"
    pure_env = dict(os.environ, BRDCT_COMPILED="0")
    comp_env = dict(os.environ, BRDCT_COMPILED="1", BRDCT_COMPILED_DIR=str(build))
    identity = [sys.executable, "-m", "tools.benchmarks.output_identity"]
    r = subprocess.run(identity + ["record", str(ref)], cwd=REPO, env=pure_env,
                       capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, r.stderr[-2000:]
    assert "build of the tick: pure (plant physics: pure)" in r.stderr
    r = subprocess.run(identity + ["check", str(ref)], cwd=REPO, env=comp_env,
                       capture_output=True, text=True, timeout=900)
    assert "build of the tick: compiled (plant physics: compiled)" in r.stderr, r.stderr[-2000:]
    assert r.returncode == 0 and "8 runs, identical" in r.stdout, r.stdout + r.stderr[-2000:]

    out = tmp_path / "bench"
    r = subprocess.run([sys.executable, "-m", "tools.cli.brdct", "bench", "upshift-validation",
                        "--variant", "conventional", "--out", str(out)], cwd=REPO, env=comp_env,
                       capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, r.stderr[-2000:]
    fw = json.loads((out / "firmware_summary.json").read_text())
    assert fw["build"] == "compiled"
    assert json.loads((out / "result.json").read_text())["plant"]["build"] == "compiled"   # the plant process
    assert fw["shift_count"] == 1 and fw["fault_code"] == 0
