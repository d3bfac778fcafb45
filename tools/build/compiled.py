"""``brdct compile``: the tick-path modules compiled with mypyc, as an opt-in build.

What is compiled, where it goes and how a process picks it up is brdct_common/build_mode.py;
why, and the measured gain: docs/speed_notes.md.

The build never touches the source tree: the sources are copied into a stage next to the
output directory, mypyc compiles there (it writes its C files and extension modules beside
the sources it reads), and only the extension modules are moved out. The manifest, with the
digest of every source file the stage held, is written last, so an interrupted build leaves
no directory that :func:`build_mode.check_build` would accept.
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from importlib import metadata
from pathlib import Path

from brdct_common import build_mode

EXIT_OK, EXIT_COMPILE_FAILED, EXIT_USAGE = 0, 1, 2


class CompileError(RuntimeError):
    """mypyc rejected the sources or the C build failed; the message points at build.log."""


def mypy_version() -> str | None:
    """The installed mypy (which carries mypyc), or None without the ``compiled`` extra."""
    try:
        return metadata.version("mypy")
    except metadata.PackageNotFoundError:
        return None


def _stage_sources(stage: Path) -> None:
    for pkg in build_mode.SOURCE_PACKAGES:
        shutil.copytree(build_mode.REPO_ROOT / pkg, stage / pkg,
                        ignore=shutil.ignore_patterns("__pycache__", "*.so", "*.c"))


def build(out: Path, *, log=print) -> dict:
    """Compile :data:`build_mode.COMPILED_MODULES` into ``out``; the manifest written.

    Raises CompileError if mypyc fails (its output is kept in ``out/build.log``) or if the
    sources changed while it ran (the build would not be of what the repository holds).
    """
    version = mypy_version()
    if version is None:
        raise CompileError("mypy is not installed: install the 'compiled' extra (scripts/setup.sh)")
    out = out.resolve()
    out.parent.mkdir(parents=True, exist_ok=True)
    stage = Path(tempfile.mkdtemp(prefix=".stage-", dir=out.parent))
    try:
        _stage_sources(stage)
        staged = build_mode.source_digests(stage)
        targets = [m.replace(".", "/") + ".py" for m in build_mode.COMPILED_MODULES]
        # a compiled build must not be compiled against (or import) an older compiled build
        env = {k: v for k, v in os.environ.items()
               if k not in (build_mode.ENV_SELECT, build_mode.ENV_DIR)}
        cmd = [sys.executable, "-m", "mypyc", "--follow-imports=silent", *targets]
        log(f"brdct compile: mypyc {version}, {len(targets)} modules, in {stage}")
        t0 = time.monotonic()
        proc = subprocess.run(cmd, cwd=stage, env=env, capture_output=True, text=True)
        elapsed = time.monotonic() - t0
        if out.exists():
            shutil.rmtree(out)
        for pkg in build_mode.COMPILED_PACKAGES:
            (out / pkg).mkdir(parents=True)
        (out / "build.log").write_text(f"$ {' '.join(cmd)}\n{proc.stdout}\n{proc.stderr}")
        if proc.returncode != 0:
            tail = (proc.stdout + proc.stderr).strip().splitlines()[-5:]
            raise CompileError(f"mypyc failed (exit {proc.returncode}) after {elapsed:.0f} s; "
                               f"{out / 'build.log'} has it all; last lines:\n" + "\n".join(tail))
        suffix = build_mode.extension_suffix()
        for m in build_mode.COMPILED_MODULES:
            pkg, _, mod = m.partition(".")
            so = stage / pkg / f"{mod}{suffix}"
            if not so.is_file():
                raise CompileError(f"mypyc ended without {pkg}/{so.name}; see {out / 'build.log'}")
            shutil.move(str(so), out / pkg / so.name)
        shared = sorted(stage.glob(f"*__mypyc{suffix}"))
        (out / build_mode.SHARED_DIR).mkdir()
        for so in shared:                    # the runtime shared by the modules of one group
            shutil.move(str(so), out / build_mode.SHARED_DIR / so.name)
        if build_mode.source_digests() != staged:
            raise CompileError("the sources changed while mypyc ran: run `brdct compile` again")
        manifest = {"format": build_mode.MANIFEST_FORMAT,
                    "interpreter": build_mode.interpreter_tag(),
                    "mypy": version,
                    "built_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
                    "compile_s": round(elapsed, 1),
                    "modules": list(build_mode.COMPILED_MODULES),
                    "shared_libraries": [so.name for so in shared],
                    "sources": staged}
        (out / build_mode.MANIFEST_NAME).write_text(json.dumps(manifest, indent=1) + "\n")
        log(f"brdct compile: {len(targets)} modules in {elapsed:.0f} s -> {out} "
            f"(run with {build_mode.ENV_SELECT}=1)")
        return manifest
    finally:
        shutil.rmtree(stage, ignore_errors=True)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="brdct compile", description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=None,
                    help=f"build directory (default: {build_mode.ENV_DIR} or build/compiled)")
    ap.add_argument("--check", action="store_true",
                    help="only say whether the build matches the sources (exit 0) or not (exit 1)")
    args = ap.parse_args(argv)
    out = args.out if args.out is not None else build_mode.build_dir_from_env()
    if args.check:
        try:
            m = build_mode.check_build(out)
        except build_mode.CompiledBuildError as e:
            print(f"brdct compile --check: {e}", file=sys.stderr)
            return EXIT_COMPILE_FAILED
        print(f"brdct compile --check: {out} matches the sources "
              f"({len(m['modules'])} modules, mypy {m['mypy']}, built {m['built_utc']})")
        return EXIT_OK
    if mypy_version() is None:
        print("brdct compile: mypy is not installed: install the 'compiled' extra "
              "(scripts/setup.sh installs it)", file=sys.stderr)
        return EXIT_USAGE
    try:
        build(out)
    except CompileError as e:
        print(f"brdct compile: {e}", file=sys.stderr)
        return EXIT_COMPILE_FAILED
    return EXIT_OK


if __name__ == "__main__":
    sys.exit(main())
