#!/usr/bin/env python3
"""Does every runtime dependency of felfw install on the cab computer from wheels alone?

    check_aarch64_wheels.py [--pyproject ../pyproject.toml] [--glibc 2.36 | --platform TAG ...]
                            [--python 3.11] [--keep DIR] [--json]

Runs `pip download --only-binary=:all: --platform <tag> --python-version <v>` for the
[project].dependencies of pyproject.toml (and, pip resolving them, their dependencies), so a
Raspberry Pi never has to compile numpy or scipy. Prints one line per wheel and a verdict,
or one JSON object with --json; exits 0 when everything resolved to wheels, 1 otherwise.
--keep DIR keeps the downloaded wheels: `install.sh --wheelhouse DIR` installs from them offline
(put the felfw wheel in the same folder).

Raspberry Pi OS bookworm (arm64) has CPython 3.11 and glibc 2.36: every manylinux wheel up to
manylinux_2_36 runs there. pip does not widen a --platform tag to older glibc versions, so
--glibc 2.36 (the default) passes manylinux2014_aarch64 and each manylinux_2_17..2_36 tag.
--platform manylinux2014_aarch64 alone is stricter than the Pi needs: eclipse-zenoh 1.x ships
its aarch64 wheel as manylinux_2_28 only (docs/deploy.md has the measured result).
"""

from __future__ import annotations

import argparse
import json
import re
import subprocess
import sys
import tempfile
import tomllib
from pathlib import Path

PI_OS_GLIBC = "2.36"  # Raspberry Pi OS / Debian bookworm
_WHEEL = re.compile(r"^(?P<name>[^-]+)-(?P<version>[^-]+)(?:-\d[^-]*)?-(?P<python>[^-]+)-(?P<abi>[^-]+)-(?P<platform>[^-]+)\.whl$")


def glibc_platforms(glibc: str, arch: str = "aarch64") -> list[str]:
    """The manylinux tags a system with this glibc runs: manylinux2014 and 2_17 .. glibc."""
    major, minor = (int(x) for x in glibc.split("."))
    if major != 2 or minor < 17:
        raise ValueError(f"--glibc {glibc}: expected 2.17 or newer")
    return [f"manylinux2014_{arch}"] + [f"manylinux_2_{m}_{arch}" for m in range(17, minor + 1)]


def runtime_dependencies(pyproject: Path) -> list[str]:
    data = tomllib.loads(pyproject.read_text())
    deps = data.get("project", {}).get("dependencies")
    if not deps:
        raise ValueError(f"{pyproject}: no [project].dependencies")
    return list(deps)


def wheel_info(path: Path) -> dict[str, str]:
    m = _WHEEL.match(path.name)
    if not m:
        return {"file": path.name, "name": path.name, "version": "?", "platform": "not a wheel"}
    return {"file": path.name, "name": m["name"], "version": m["version"], "platform": m["platform"]}


def check(deps: list[str], platforms: list[str], python: str, dest: Path) -> dict:
    abi = "cp" + python.replace(".", "")
    cmd = [sys.executable, "-m", "pip", "download", "--disable-pip-version-check", "--only-binary=:all:",
           "--python-version", python, "--implementation", "cp", "--abi", abi, "--abi", "abi3", "--abi", "none",
           "-d", str(dest)]
    for plat in platforms:
        cmd += ["--platform", plat]
    proc = subprocess.run(cmd + deps, capture_output=True, text=True)
    wheels = sorted((wheel_info(p) for p in dest.iterdir()), key=lambda w: w["name"].lower())
    not_wheels = [w["file"] for w in wheels if w["platform"] == "not a wheel"]
    error = None
    if proc.returncode != 0:
        lines = [ln for ln in proc.stderr.splitlines() if ln.startswith("ERROR")]
        error = lines[0] if lines else (proc.stderr.strip().splitlines() or ["pip download failed"])[-1]
    return {"ok": proc.returncode == 0 and not not_wheels, "platforms": platforms, "python": python,
            "dependencies": deps, "wheels": wheels, "native": sorted(w["name"] for w in wheels if w["platform"] != "any"),
            "not_wheels": not_wheels, "error": error}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--pyproject", type=Path, default=Path(__file__).resolve().parents[1] / "pyproject.toml")
    ap.add_argument("--glibc", default=PI_OS_GLIBC, help="target glibc: accept every manylinux tag up to it")
    ap.add_argument("--platform", action="append", default=None,
                    help="exact wheel platform tag (repeatable); replaces --glibc")
    ap.add_argument("--python", default="3.11", help="target CPython version (Raspberry Pi OS bookworm: 3.11)")
    ap.add_argument("--keep", type=Path, default=None, help="keep the downloaded wheels in this folder")
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    args = ap.parse_args(argv)
    try:
        deps = runtime_dependencies(args.pyproject)
        platforms = args.platform or glibc_platforms(args.glibc)
    except (OSError, ValueError, tomllib.TOMLDecodeError) as exc:
        print(f"check_aarch64_wheels: {exc}", file=sys.stderr)
        return 2
    if args.keep is not None:
        args.keep.mkdir(parents=True, exist_ok=True)
        result = check(deps, platforms, args.python, args.keep)
    else:
        with tempfile.TemporaryDirectory(prefix="felfw-wheels-") as tmp:
            result = check(deps, platforms, args.python, Path(tmp))
    if args.json:
        print(json.dumps(result))
    else:
        for w in result["wheels"]:
            print(f"{w['name']:<24} {w['version']:<14} {w['platform']}")
        verdict = "every dependency has a wheel" if result["ok"] else f"FAILED: {result['error'] or result['not_wheels']}"
        where = platforms[0] if len(platforms) == 1 else f"{platforms[0]} .. {platforms[-1]}"
        print(f"{len(result['wheels'])} wheels for {where} / CPython {args.python}: {verdict}")
    return 0 if result["ok"] else 1


if __name__ == "__main__":
    sys.exit(main())
