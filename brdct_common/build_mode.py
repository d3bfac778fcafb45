"""Which build of the tick modules this process runs: pure Python or the mypyc-compiled one.

The firmware is written and tested in pure Python. ``brdct compile`` (tools/build/compiled.py)
compiles the tick-path modules of :data:`COMPILED_MODULES` with mypyc into a directory outside
the source tree, ``build/compiled`` by default, with a manifest of the sources it compiled.
A process runs the compiled modules only when it is asked to, with ``BRDCT_COMPILED=1`` in its
environment (children such as the firmware process of ``brdct bench`` inherit it); the
directory can be moved with ``BRDCT_COMPILED_DIR``. Why compiled, and what it costs:
docs/speed_notes.md.

A compiled build is a snapshot of the sources. A build whose sources were edited since would
run code that is no longer in the repository, so :func:`select` refuses it: every ``.py`` file
of :data:`SOURCE_PACKAGES` (all that mypyc read to compile the tick and the plant's physics) must
hash to what the manifest recorded, and the build must be for this interpreter. A refused build raises
CompiledBuildError (an ImportError) naming the file and the command that rebuilds; it never falls back to pure Python
silently, since a benchmark or a bench run would then report the wrong thing.

Only the packages of :data:`COMPILED_PACKAGES` are redirected (the firmware, the plant's physics
step and process loop, and brdct_common's receive supervision; the two processes choose alike, as they inherit the
variable): each ``__path__`` gets the build directory in front,
where the import system finds the extension modules before the sources (extension modules
come first in a path entry's loaders); the modules not compiled (calibration, application,
shift_controller, codec, can_node, ...) still load from the sources, so their ``__file__``-relative files
(params, generated coefficients) are found as before.

``brdct_common`` holds this module, so its ``__init__`` calls :func:`select_deferred`, not
:func:`select`: a refused build must not make ``brdct_common.build_mode`` unimportable (the CLI
reports the refusal in one line with CompiledBuildError, and ``brdct compile`` must still be able
to rebuild with BRDCT_COMPILED=1 set). The refusal moves to the import of each compiled
``brdct_common`` module instead, which raises the same CompiledBuildError; firmware_py and
plant_sim refuse at their own import as before. This module itself is never compiled (it is
what decides whether compiled modules load) and imports nothing of the project.

In the compiled rx_monitor a frame whose ``data`` is None (raw bus input) is handled as before (a
bad length, an ERROR for its E2E_SM): ``process`` reads ``msg.data`` with ``getattr`` into a variable
typed ``object``, so mypyc inserts no bytearray check (tests/test_rx_monitor.py).
"""
from __future__ import annotations

import hashlib
import json
import os
import sys
from pathlib import Path

ENV_SELECT = "BRDCT_COMPILED"
ENV_DIR = "BRDCT_COMPILED_DIR"
MANIFEST_NAME = "manifest.json"
MANIFEST_FORMAT = 2              # 2: qualified module names, plant_sim too
REBUILD = "brdct compile"


class CompiledBuildError(ImportError):
    """BRDCT_COMPILED asks for a compiled build that is missing, stale or for another interpreter."""

# the tick-path modules mypyc compiles (docs/speed_notes.md says why the others are not):
# application (soft_reset re-runs __init__; benchmarks replace app.tick on the instance),
# shift_controller (its H-inf kernels are generated with exec, which mypyc does not see);
# in brdct_common: codec (exec-generated kernels), can_node (a RuntimeError subclass), e2e.py
# (exec-generated CRCs, a method replaced per instance, 4 mypy errors; its per-frame CRC runs
# inside the codec's generated code anyway), build_mode (this module: decides what loads)
COMPILED_MODULES = tuple(f"firmware_py.{m}" for m in (
    "estimation", "supervision", "control", "actuator_control", "torque_observer", "phases",
    "fault_monitor", "slip_guard", "pack_model", "tick_state", "frames",
    "disturbance_observer", "drive_torque_estimator", "offgoing_torque_estimator",
    "launch_control", "mu_adaptation", "reference_planner", "actuator_plausibility",
    "touch_point_adaptation", "safe_state",
)) + tuple(f"plant_sim.{m}" for m in (
    # the bench's physics step and its process loop (process.py: frames, commands, truth row);
    # the scenarios (per-run scripts) and the recording (brdct_common.recording) stay pure
    "bench", "friction", "clutch_pack", "thermal", "sensors", "power_source", "clutch_capacity",
    "process",
)) + tuple(f"brdct_common.{m}" for m in (
    # the receive supervision every received frame goes through (per frame, both nodes)
    "rx_monitor", "e2e_state_machine",
))
# the packages whose sources mypyc reads; a change in any of them makes a build stale
SOURCE_PACKAGES = ("firmware_py", "brdct_common", "plant_sim")
# the packages a compiled build redirects (each calls select() from its __init__)
COMPILED_PACKAGES = ("firmware_py", "plant_sim", "brdct_common")

# where in a build mypyc's shared runtime library goes (the only directory put on sys.path)
SHARED_DIR = "_mypyc_shared"

REPO_ROOT = Path(__file__).resolve().parent.parent


def default_build_dir() -> Path:
    """Where ``brdct compile`` writes and BRDCT_COMPILED=1 reads, unless BRDCT_COMPILED_DIR says."""
    return REPO_ROOT / "build" / "compiled"


def build_dir_from_env(environ: dict[str, str] | os._Environ[str] = os.environ) -> Path:
    d = environ.get(ENV_DIR, "")
    return Path(d) if d else default_build_dir()


def source_digests(root: Path = REPO_ROOT) -> dict[str, str]:
    """sha256 of every .py file of :data:`SOURCE_PACKAGES` under ``root``, by posix path."""
    out: dict[str, str] = {}
    for pkg in SOURCE_PACKAGES:
        for p in sorted((root / pkg).rglob("*.py")):
            rel = p.relative_to(root).as_posix()
            if "__pycache__" in rel:
                continue
            out[rel] = hashlib.sha256(p.read_bytes()).hexdigest()
    return out


def interpreter_tag() -> str:
    """The tag a build must match: extension modules are built for one interpreter and ABI."""
    return f"{sys.implementation.cache_tag}-{sys.platform}"


def extension_suffix() -> str:
    import sysconfig
    return str(sysconfig.get_config_var("EXT_SUFFIX"))


def check_build(build_dir: Path, root: Path = REPO_ROOT) -> dict:
    """The manifest of a build that matches the sources under ``root``; CompiledBuildError otherwise.

    The message names what is wrong (no build, other interpreter, missing module, which source
    changed) and how to rebuild.
    """
    mpath = build_dir / MANIFEST_NAME
    where = f"{ENV_SELECT}=1 but the compiled build in {build_dir}"
    try:
        manifest = json.loads(mpath.read_text())
    except FileNotFoundError:
        raise CompiledBuildError(f"{where} does not exist ({mpath} missing): run `{REBUILD}`") from None
    except (OSError, ValueError) as e:
        raise CompiledBuildError(f"{where} has an unreadable {MANIFEST_NAME} ({e}): run `{REBUILD}`") from None
    if not isinstance(manifest, dict) or manifest.get("format") != MANIFEST_FORMAT:
        raise CompiledBuildError(f"{where}: {MANIFEST_NAME} is not format {MANIFEST_FORMAT}: run `{REBUILD}`")
    if manifest.get("interpreter") != interpreter_tag():
        raise CompiledBuildError(f"{where} is for interpreter {manifest.get('interpreter')!r}, "
                          f"this one is {interpreter_tag()!r}: run `{REBUILD}`")
    built = manifest.get("sources")
    if not isinstance(built, dict):
        raise CompiledBuildError(f"{where}: {MANIFEST_NAME} has no 'sources' table: run `{REBUILD}`")
    now = source_digests(root)
    changed = sorted(k for k in now if k in built and built[k] != now[k])
    added = sorted(k for k in now if k not in built)
    removed = sorted(k for k in built if k not in now)
    if changed or added or removed:
        parts = []
        for label, names in (("changed", changed), ("new", added), ("removed", removed)):
            if names:
                more = f" and {len(names) - 3} more" if len(names) > 3 else ""
                parts.append(f"{label}: {', '.join(names[:3])}{more}")
        raise CompiledBuildError(f"{where} is stale, sources differ from the build ({'; '.join(parts)}): "
                          f"run `{REBUILD}`")
    suffix = extension_suffix()
    for name in manifest.get("modules", ()):
        pkg, _, mod = str(name).partition(".")
        so = build_dir / pkg / f"{mod}{suffix}"
        if not so.is_file():
            raise CompiledBuildError(f"{where} lacks {pkg}/{so.name} for {name}: run `{REBUILD}`")
    return manifest


def select(package_path: list[str], package: str = "firmware_py",
           environ: dict[str, str] | os._Environ[str] = os.environ) -> str:
    """Put the compiled build of ``package`` in front of ``package_path`` if BRDCT_COMPILED=1;
    the mode chosen.

    Called once by the ``__init__.py`` of each of :data:`COMPILED_PACKAGES` with its ``__path__``.
    """
    value = environ.get(ENV_SELECT, "")
    if value in ("", "0"):
        return "pure"
    if value != "1":
        raise CompiledBuildError(f"{ENV_SELECT}={value!r}: expected 1 (compiled) or 0 / unset (pure Python)")
    build_dir = build_dir_from_env(environ)
    check_build(build_dir)
    # mypyc's modules import their shared library ('<hash>__mypyc') as a top-level module. It
    # sits in a directory of its own: build_dir itself on sys.path would make its package
    # directories (no __init__.py) importable as namespace packages ahead of an editable
    # install's finder, and a later `import plant_sim` would get the empty one
    shared = str(build_dir / SHARED_DIR)
    if shared not in sys.path:
        sys.path.insert(0, shared)
    package_path.insert(0, str(build_dir / package))
    return "compiled"


class _RefusedBuild:
    """A meta path finder that refuses the compiled modules of a package whose build was refused
    (:func:`select_deferred`): importing one raises the refusal instead of loading its source."""

    def __init__(self, names: frozenset[str], error: CompiledBuildError):
        self.names = names
        self.error = error

    def find_spec(self, fullname: str, path: object = None, target: object = None) -> None:
        if fullname in self.names:
            raise CompiledBuildError(str(self.error))
        return None


def select_deferred(package_path: list[str], package: str = "brdct_common",
                    environ: dict[str, str] | os._Environ[str] = os.environ) -> str:
    """:func:`select` for the package that holds this module (module docstring): a refused build
    does not fail the package's import; the import of each of its compiled modules raises the
    refusal instead. The mode chosen: "pure", "compiled" or "refused"."""
    try:
        return select(package_path, package, environ)
    except CompiledBuildError as e:
        names = frozenset(m for m in COMPILED_MODULES if m.partition(".")[0] == package)
        sys.meta_path.insert(0, _RefusedBuild(names, e))
        return "refused"


def module_is_compiled(module: object) -> bool:
    """True if ``module`` was loaded from an extension module (the compiled build)."""
    return str(getattr(module, "__file__", "")).endswith(extension_suffix())
