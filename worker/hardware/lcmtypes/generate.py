"""Regenerate the Python LCM types in `drake/` from the `.lcm` definitions beside this file.

`python -m worker.hardware.lcmtypes.generate` (or `make lcmtypes`) rewrites `drake/`;
`--check` only compares and exits 1 when the committed files differ. lcm-gen ships with the
`lcm` package (the `hardware` extra). The output is committed so that importing the connector
needs the `lcm` runtime only, and a test regenerates it to prove the files are lcm-gen's.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
PACKAGE = "drake"  # Drake's LCM package: the generated module path is drake/<type>.py


def definitions() -> list[Path]:
    return sorted(HERE.glob("*.lcm"))


def lcm_gen() -> str:
    """The lcm-gen executable of the installed `lcm` package (PATH as a fallback)."""
    import lcm

    exe = Path(lcm.LCM_BIN_DIR) / "lcm-gen"
    if exe.is_file():
        return str(exe)
    found = shutil.which("lcm-gen")
    if found is None:
        raise FileNotFoundError("lcm-gen not found: pip install 'lcm>=1.5'")
    return found


def generate(out_dir: Path) -> dict[str, bytes]:
    """Run lcm-gen -p on every definition into a fresh directory; {relative path: content}."""
    with tempfile.TemporaryDirectory() as tmp:
        cmd = [lcm_gen(), "-p", "--ppath", tmp, *map(str, definitions())]
        subprocess.run(cmd, check=True, capture_output=True)
        root = Path(tmp) / PACKAGE
        files = {p.name: p.read_bytes() for p in sorted(root.glob("*.py"))}
    out_dir.mkdir(parents=True, exist_ok=True)
    for name, data in files.items():
        (out_dir / name).write_bytes(data)
    return files


def committed() -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted((HERE / PACKAGE).glob("*.py"))}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="compare only; exit 1 on a difference")
    args = ap.parse_args(argv)
    if args.check:
        with tempfile.TemporaryDirectory() as tmp:
            fresh = generate(Path(tmp))
        diff = sorted(set(fresh.items()) ^ set(committed().items()))
        for name in sorted({n for n, _ in diff}):
            print(f"differs: {PACKAGE}/{name}", file=sys.stderr)
        return 1 if diff else 0
    target = HERE / PACKAGE
    for old in target.glob("*.py"):
        os.remove(old)
    for name in generate(target):
        print(f"wrote {target / name}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
