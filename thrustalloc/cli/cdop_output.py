"""The summaries of ``thrustalloc cdop`` as text for people, JSON and CSV for scripts.

The keys of each format are listed in :data:`EPILOG` (the command's ``--help``) and in
the user guide's page on CDOP at scale.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from typing import Any

from thrustalloc.cdop_sizes import MAX_GROUPS, PERCENTILES, SizeSummary
from thrustalloc.cdop_stats import FINE_BINS
from thrustalloc.cli._format import plain, to_csv, to_table

__all__ = ["CSV_TABLES", "EPILOG", "summary_csv", "summary_json", "summary_table"]

#: The tables ``--format csv`` can write (``--csv-table``), and their columns.
CSV_TABLES: dict[str, list[str]] = {
    "summary": [
        "size", "subsets", "rank6", "spanning", "counted", "count", "cdop_min",
        *[f"cdop_p{p}" for p in PERCENTILES], "cdop_max", "percentile_error", "distinct_groups",
    ],
    "histogram": ["size", "bin", "cdop_from", "cdop_to", "subsets"],
    "best": ["size", "rank", "cdop", "spanning", "thrusters"],
    "groups": ["size", "cdop", "subsets"],
}  # fmt: skip

#: The grouped table's columns, as the command has always printed them.
GROUP_COLUMNS = [
    ("size", "thrusters", None),
    ("cdop", "CDOP", ".4f"),
    ("subsets", "subsets", None),
]

_PCT = ", ".join(f"p{p}" for p in PERCENTILES)

EPILOG = f"""\
For each subset size: how many subsets there are, how many have rank 6 and how many
positively span R^6; the CDOP minimum, percentiles ({_PCT}) and maximum over the
rank-6 subsets (with --controllable: over the positively spanning ones); a histogram;
the best subsets (smallest CDOP; equal values in thruster order); and, where the
values repeat (at most --max-groups distinct values, default {MAX_GROUPS}), the
grouped table of the paper's Table 2: each distinct CDOP with its number of subsets.
Counts, minimum, maximum and best subsets are exact; a percentile is the middle of
the bin holding it in a histogram of {FINE_BINS:,} bins between the least and greatest
CDOP a subset of that size can have, so within percentile_error of the exact value
(numpy.percentile, method="inverted_cdf").

JSON: {{"layout", "thrusters", "counted": "rank6"|"spanning", "fine_bins",
"sizes": [{{"size", "subsets", "rank6", "spanning" (null: not tested, layouts above
~50 thrusters), "count", "cdop_min", "cdop_max", "percentiles": {{"p5", ...}},
"percentile_error", "histogram": {{"edges", "counts"}}, "best": [{{"rank", "cdop",
"thrusters", "spanning"}}], "distinct_groups" (null: more than 100,000 distinct values),
"groups": [{{"cdop", "subsets"}}] or null}}]}}.

CSV (--csv-table, one table): summary: {",".join(CSV_TABLES["summary"])};
histogram: {",".join(CSV_TABLES["histogram"])}; best: {",".join(CSV_TABLES["best"])}
(thrusters separated by spaces); groups: {",".join(CSV_TABLES["groups"])}.

--all --output FILE: every counted subset, one row each, streamed to FILE (never held
in memory): CSV size,cdop,spanning,thrusters; JSON a list of {{"size", "cdop",
"spanning", "thrusters"}}; table the same columns aligned. The summary then goes to
standard output.
"""


def _size_dict(s: SizeSummary) -> dict[str, Any]:
    edges, counts = s.histogram
    return {
        "size": s.size,
        "subsets": s.subsets,
        "rank6": s.rank6,
        "spanning": s.spanning,
        "count": s.count,
        "cdop_min": s.cdop_min,
        "cdop_max": s.cdop_max,
        "percentiles": {f"p{p}": v for p, v in s.percentiles.items()},
        "percentile_error": s.percentile_error,
        "histogram": {"edges": plain(edges), "counts": plain(counts)},
        "best": [
            {"rank": b.rank, "cdop": b.cdop, "thrusters": list(b.names), "spanning": b.spanning}
            for b in s.best
        ],
        "distinct_groups": s.distinct_groups,
        "groups": None
        if s.groups is None
        else [{"cdop": g.cdop, "subsets": g.subsets} for g in s.groups],
    }


def summary_json(summaries: Sequence[SizeSummary], layout: str, n: int, counted: str) -> str:
    """The JSON document (keys in :data:`EPILOG`)."""
    doc = {
        "layout": layout,
        "thrusters": n,
        "counted": counted,
        "fine_bins": FINE_BINS,
        "sizes": [_size_dict(s) for s in summaries],
    }
    return json.dumps(doc, indent=2, ensure_ascii=False)


def _rows(summaries: Sequence[SizeSummary], table: str) -> list[dict[str, Any]]:
    rows: list[dict[str, Any]] = []
    for s in summaries:
        if table == "summary":
            rows.append(
                {
                    "size": s.size, "subsets": s.subsets, "rank6": s.rank6,
                    "spanning": s.spanning, "counted": s.counted, "count": s.count,
                    "cdop_min": s.cdop_min, "cdop_max": s.cdop_max,
                    **{f"cdop_p{p}": v for p, v in s.percentiles.items()},
                    "percentile_error": s.percentile_error if s.count else None,
                    "distinct_groups": s.distinct_groups,
                }
            )  # fmt: skip
        elif table == "histogram":
            edges, counts = s.histogram
            rows += [
                {"size": s.size, "bin": i + 1, "cdop_from": float(edges[i]),
                 "cdop_to": float(edges[i + 1]), "subsets": int(c)}
                for i, c in enumerate(counts.tolist())
            ]  # fmt: skip
        elif table == "best":
            rows += [
                {"size": s.size, "rank": b.rank, "cdop": b.cdop,
                 "spanning": b.spanning, "thrusters": " ".join(b.names)}
                for b in s.best
            ]  # fmt: skip
        else:
            rows += [
                {"size": g.size, "cdop": g.cdop, "subsets": g.subsets} for g in s.groups or ()
            ]
    return rows


def summary_csv(summaries: Sequence[SizeSummary], table: str) -> str:
    """One of :data:`CSV_TABLES` as CSV."""
    return to_csv(_rows(summaries, table), CSV_TABLES[table])


def _bar(count: int, top: int, width: int = 30) -> str:
    return "#" * (round(width * count / top) if top else 0)


def summary_table(summaries: Sequence[SizeSummary], title: str, notes: Sequence[str] = ()) -> str:
    """The text report: summary, histograms, best subsets and grouped table."""
    shown = [s for s in summaries if s.count]
    what = "positively spanning" if summaries and summaries[0].counted == "spanning" else "rank-6"
    out = [f"{title}: CDOP of the {what} subsets of each size", ""]
    cols = [("size", "size", None), ("subsets", "subsets", None), ("rank6", "rank 6", None),
            ("spanning", "spanning", None), ("cdop_min", "min", ".4f"),
            *[(f"cdop_p{p}", f"p{p}", ".4f") for p in PERCENTILES],
            ("cdop_max", "max", ".4f"), ("distinct_groups", "groups", None)]  # fmt: skip
    rows = _rows(summaries, "summary")
    for r in rows:
        if r["distinct_groups"] is None and r["count"]:
            r["distinct_groups"] = "many"
    out.append(to_table(rows, cols))
    if shown:
        err = max(s.percentile_error for s in shown)
        out.append(
            f"(percentiles within {err:.2g} from a {FINE_BINS:,}-bin histogram per size; "
            "counts, min and max exact)"
        )
    out += list(notes)
    for s in shown:
        if s.groups:
            continue  # the grouped table below is this size's exact histogram
        edges, counts = s.histogram
        top = int(counts.max())
        hist = [
            {"from": float(edges[i]), "to": float(edges[i + 1]), "subsets": int(c),
             "bar": _bar(int(c), top)}
            for i, c in enumerate(counts.tolist())
        ]  # fmt: skip
        out += ["", f"{s.size} thrusters: subsets per CDOP bin"]
        out.append(to_table(hist, [("from", "from", ".4f"), ("to", "to", ".4f"),
                                   ("subsets", "subsets", None), ("bar", "", None)]))  # fmt: skip
    best = _rows(shown, "best")
    if best:
        for r in best:
            r["spans"] = {True: "yes", False: "no", None: "-"}[r["spanning"]]
        out += ["", "best subsets of each size (smallest CDOP; equal values in thruster order)"]
        out.append(to_table(best, [("size", "size", None), ("rank", "rank", None),
                                   ("cdop", "CDOP", ".4f"), ("spans", "spans", None),
                                   ("thrusters", "thrusters", None)]))  # fmt: skip
    groups = _rows([s for s in shown if s.groups], "groups")
    if groups:
        out += ["", "CDOP groups (each distinct value and its number of subsets)"]
        out.append(to_table(groups, GROUP_COLUMNS))
    return "\n".join(out)
