"""Time how long each kind of hostile layout or demand file takes to be refused.

Run: ``python benchmarks/bench_bad_files.py [--repeat 3]``. The target is well under a
second for every file (the largest are the files just under the size limits, which
must be parsed before their content can be refused). Prints one line per file: the
best time over ``--repeat`` loads and the first words of the error.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

import thrustalloc as ta
from thrustalloc import files

BOMB = "".join(f"{c}: &{c} [{','.join(['*' + p] * 9)}]\n" for p, c in zip("abcdefgh", "bcdefghi"))
BOMB = 'a: &a ["lol","lol","lol","lol","lol","lol","lol","lol","lol"]\n' + BOMB
BOMB += "thrusters: *i\n"


def _thrusters(n: int) -> list[dict]:
    return [
        {"name": f"T{i}", "position": [0.1, 0.2, 0.3], "direction": [1.0, 0.0, 0.0], "f_max": 0.04}
        for i in range(n)
    ]


def _toml(n: int) -> str:
    out = []
    for t in _thrusters(n):
        out.append("[[thrusters]]")
        out += [f"{k} = {json.dumps(v)}" for k, v in t.items()]
    return "\n".join(out) + "\n"


def cases(folder: Path) -> list[tuple[str, Path, Callable[[Path], object]]]:
    """(label, file, loader) for every hostile file written into ``folder``."""
    rng = np.random.default_rng(0)
    out: list[tuple[str, Path, Callable[[Path], object]]] = []

    def layout(label: str, name: str, content: str | bytes) -> None:
        p = folder / name
        p.write_bytes(content if isinstance(content, bytes) else content.encode())
        out.append((label, p, ta.load_config))

    def demands(label: str, name: str, content: str | bytes) -> None:
        p = folder / name
        p.write_bytes(content if isinstance(content, bytes) else content.encode())
        out.append((label, p, ta.load_demands))

    layout("random bytes", "rand.toml", rng.bytes(400_000))
    layout(
        "UTF-16 without BOM",
        "u16.json",
        json.dumps({"thrusters": _thrusters(2)}).encode("utf-16-le"),
    )
    layout("YAML alias bomb", "bomb.yaml", BOMB)
    n_big = files.MAX_THRUSTERS + 1
    layout(f"{n_big} thrusters, JSON", "many.json", json.dumps({"thrusters": _thrusters(n_big)}))
    layout(f"{n_big} thrusters, TOML", "many.toml", _toml(n_big))
    yaml_text = "thrusters:\n" + "".join(
        f"- {{name: T{i}, position: [0.1, 0.2, 0.3], direction: [1, 0, 0], f_max: 0.04}}\n"
        for i in range(n_big)
    )
    layout(f"{n_big} thrusters, YAML", "many.yaml", yaml_text)
    near = files.MAX_LAYOUT_BYTES - 1000
    layout("TOML just under the size limit", "near.toml", _toml(2) + "#" + " " * near)
    layout(
        "YAML just under the size limit, one flow list",
        "flat.yaml",
        "thrusters: [" + ",".join(["0"] * (near // 2)) + "]\n",
    )
    layout(
        "deep nesting, JSON", "deep.json", '{"thrusters": ' + "[" * 200_000 + "]" * 200_000 + "}"
    )
    layout("file above the size limit", "huge.json", " " * (files.MAX_LAYOUT_BYTES + 1))
    layout(
        "long name",
        "name.json",
        json.dumps({"thrusters": [{**_thrusters(1)[0], "name": "x" * 400_000}]}),
    )
    rows = "name,Tx,Ty,Tz,Fx,Fy,Fz\n" + "".join(
        f"d{i},0,0,0,0.01,0.01,0.02\n" for i in range(files.MAX_DEMANDS + 1)
    )
    demands(f"{files.MAX_DEMANDS + 1} demands, CSV", "many.csv", rows)
    demands(
        "CSV with a repeated column", "dup.csv", "name,Tx,Ty,Tz,Fx,Fy,Fz,Tx\nd,0,0,0,0,0,1,0\n"
    )
    demands("random bytes demands", "rand.csv", rng.bytes(1_000_000))
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    worst = 0.0
    with tempfile.TemporaryDirectory() as tmp:
        for label, path, load in cases(Path(tmp)):
            best, message = float("inf"), ""
            for _ in range(args.repeat):
                t0 = time.perf_counter()
                try:
                    load(path)
                    message = "LOADED (not refused)"
                except ta.ThrustAllocError as exc:
                    message = str(exc).replace(str(path), path.name)
                best = min(best, time.perf_counter() - t0)
            worst = max(worst, best)
            print(f"{best * 1e3:8.1f} ms  {label:<48} {message[:70]}")
    print(f"slowest refusal: {worst * 1e3:.1f} ms (target: well under 1 s)")


if __name__ == "__main__":
    main()
