"""Ways to spoil a run's CSV, shared by the tools that read data sets (payload, identify):
each edit and the words its one-line error must contain."""

from __future__ import annotations

import math


def rewrite_column(path, column, fn):
    """Replace every value of a column by fn(line index, old text)."""
    lines = path.read_text().splitlines()
    j = lines[0].split(",").index(column)
    for i in range(1, len(lines)):
        f = lines[i].split(",")
        f[j] = fn(i, f[j])
        lines[i] = ",".join(f)
    path.write_text("\n".join(lines) + "\n")


def drop_column(path, column):
    lines = path.read_text().splitlines()
    j = lines[0].split(",").index(column)
    path.write_text("\n".join(",".join(x for k, x in enumerate(ln.split(",")) if k != j) for ln in lines) + "\n")


BAD = {
    "missing column": (lambda p: drop_column(p, "p2b"), "missing required column p2b"),
    "nan": (lambda p: rewrite_column(p, "p1a", lambda i, v: "nan" if i == 120 else v), "line 121: p1a is nan"),
    "time backwards": (lambda p: rewrite_column(p, "t", lambda i, v: "0.5" if i == 300 else v), "line 301: t = 0.5 s is not after"),
    "bar": (lambda p: rewrite_column(p, "p1a", lambda i, v: repr(float(v) / 1e5)), "p1a: max"),
    "degrees": (lambda p: rewrite_column(p, "theta1", lambda i, v: repr(math.degrees(float(v)))), "degrees instead of radians"),
}
