"""The documentation's figures, drawn from the benchmarks' JSON output (``--json PATH``).

``docs/data/table1.json`` (``bench/table1.py``), ``docs/data/synthesis.json``
(``bench/synthesis.py``) and ``docs/data/load.json`` (``bench/load.py``) become
``docs/img/table1.png``, ``docs/img/synthesis.png`` and ``docs/img/load.png``. Each data file
names the command that made it (``command``); the pages state it under the figure.

Run by the site's build (``hooks:`` in mkdocs.yml: :func:`on_pre_build`), so ``mkdocs build``
always has the figures, or alone: ``python docs/plots.py [--force]``. A figure is drawn again
only when its data file is newer (``mkdocs serve`` would otherwise rebuild forever).
"""

from __future__ import annotations

import argparse
import json
import statistics
from collections.abc import Callable
from pathlib import Path
from typing import Any

DOCS = Path(__file__).resolve().parent
DATA, IMG = DOCS / "data", DOCS / "img"

#: the methods of Table I in the order of the table, with the labels of the figure
TABLE1_METHODS = {
    "paper": "paper (random bases)",
    "random-100": "random-100",
    "lp_margin-100": "lp_margin-100",
    "all bases": "all bases",
    "exact": "exact",
}


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _note(fig: Any, doc: dict[str, Any]) -> None:
    """The command and the machine's load, in small print under the axes."""
    load = ", ".join(f"{x:g}" for x in doc.get("load_average_end", []))
    fig.text(
        0.01,
        0.005,
        f"{doc['command']}  ({doc.get('cpus', '?')} CPUs, load average at the end {load})",
        fontsize=7,
        color="0.35",
    )


def table1(doc: dict[str, Any], out: Path) -> None:
    """Table I as bars: per object the share of classic's solutions each method finds, and its
    time as a share of classic's (log scale)."""
    plt = _pyplot()
    objects = doc["objects"]
    names = [o["object"] for o in objects]
    fig, (found, time) = plt.subplots(1, 2, figsize=(11, 4.2))
    width = 0.8 / len(TABLE1_METHODS)
    for k, (method, label) in enumerate(TABLE1_METHODS.items()):
        xs = [i + (k - (len(TABLE1_METHODS) - 1) / 2) * width for i in range(len(objects))]
        found.bar(xs, [100 * (o["methods"][method]["found_share"] or 0) for o in objects], width)
        time.bar(
            xs, [100 * o["methods"][method]["time_share"] for o in objects], width, label=label
        )
    found.set_ylabel("solutions found, % of the classic hull test's")
    found.set_ylim(0, 105)
    time.set_ylabel("time, % of the classic hull test's (log)")
    time.set_yscale("log")
    for ax in (found, time):
        ax.set_xticks(range(len(objects)), names)
        ax.grid(axis="y", alpha=0.3)
    fig.legend(loc="lower center", ncol=len(TABLE1_METHODS), fontsize=8, bbox_to_anchor=(0.5, 0.03))
    fig.suptitle(
        f"Table I: mu = {doc['mu']}, m = {doc['cone_edges']}, {doc['runs']} runs per object, "
        "every vertex a candidate"
    )
    _note(fig, doc)
    fig.tight_layout(rect=(0, 0.1, 1, 1))
    fig.savefig(out, dpi=100)
    plt.close(fig)


def synthesis(doc: dict[str, Any], out: Path) -> None:
    """Per case, the epsilons of the grasps each method returned (every seed), as box plots with
    every grasp drawn as a dot."""
    plt = _pyplot()
    cases = doc["cases"]
    methods = ["guided", "random", "sampler"]
    fig, axes = plt.subplots(1, len(cases), figsize=(3.2 * len(cases), 4.2), sharey=True)
    for ax, case in zip(axes, cases, strict=True):
        data = [[e for run in case["methods"][m]["runs"] for e in run["epsilons"]] for m in methods]
        ax.boxplot(data, showfliers=False)
        ax.set_xticks(range(1, len(methods) + 1), methods)
        for i, values in enumerate(data, start=1):
            xs = [i + 0.18 * ((j % 7) / 6 - 0.5) for j in range(len(values))]
            ax.plot(xs, values, ".", alpha=0.5, markersize=4)
            if values:
                ax.annotate(
                    f"n={len(values)}",
                    (i, statistics.median(values)),
                    xytext=(16, 0),
                    textcoords="offset points",
                    fontsize=7,
                )
        ax.set_title(f"{case['object']}\n{case['candidates']}, {case['budget_s']:g} s", fontsize=9)
        ax.grid(axis="y", alpha=0.3)
    axes[0].set_ylabel("epsilon (Ferrari-Canny L1) of each returned grasp")
    fig.suptitle(
        f"Synthesis: up to {doc['count']} diverse grasps of {doc['fingers']} fingers per run, "
        f"seeds {', '.join(str(s) for s in doc['seeds'])}, the same wall-clock budget per method"
    )
    _note(fig, doc)
    fig.tight_layout(rect=(0, 0.03, 1, 1))
    fig.savefig(out, dpi=100)
    plt.close(fig)


def load(doc: dict[str, Any], out: Path) -> None:
    """The plans' latency against concurrency (p50, p95, p99), and each level's latencies as a
    distribution (the share of plans answered within a time)."""
    plt = _pyplot()
    levels = [lv for lv in doc["levels"] if lv["latencies_ms"]]
    fig, (curve, cdf) = plt.subplots(1, 2, figsize=(11, 4.2))
    conc = [lv["concurrency"] for lv in levels]
    for key, label in (("p50_ms", "p50"), ("p95_ms", "p95"), ("p99_ms", "p99")):
        curve.plot(conc, [lv[key] for lv in levels], "o-", label=label)
    curve.set_xscale("log", base=2)
    curve.set_xticks(conc, [str(c) for c in conc])
    curve.set_xlabel("concurrent clients (closed loop)")
    curve.set_ylabel("plan latency, ms")
    curve.legend()
    for lv in levels:
        lat = lv["latencies_ms"]
        share = [100 * (i + 1) / len(lat) for i in range(len(lat))]
        cdf.step(lat, share, where="post", label=f"{lv['level']}: {lv['plans_per_s']:.1f} plans/s")
    cdf.set_xscale("log")
    cdf.set_xlabel("plan latency, ms (log)")
    cdf.set_ylabel("% of the plans answered within")
    cdf.legend(fontsize=8)
    for ax in (curve, cdf):
        ax.grid(alpha=0.3)
    fig.suptitle(
        f"Load: the demo plan against grasp-planner serve, pool of {doc.get('pool_size', 2)} "
        "workers"
    )
    _note(fig, doc)
    fig.tight_layout(rect=(0, 0.03, 1, 1))
    fig.savefig(out, dpi=100)
    plt.close(fig)


FIGURES: dict[str, Callable[[dict[str, Any], Path], None]] = {
    "table1": table1,
    "synthesis": synthesis,
    "load": load,
}


def make_figures(force: bool = False) -> list[Path]:
    """Draw every figure whose data is newer than its PNG (all with ``force``); the drawn."""
    IMG.mkdir(exist_ok=True)
    drawn = []
    for name, draw in FIGURES.items():
        data, png = DATA / f"{name}.json", IMG / f"{name}.png"
        if not force and png.exists() and png.stat().st_mtime >= data.stat().st_mtime:
            continue
        draw(json.loads(data.read_text()), png)
        drawn.append(png)
    return drawn


def on_pre_build(config: Any) -> None:
    """mkdocs hook: the figures exist before the build collects the files."""
    make_figures()


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--force", action="store_true", help="draw every figure again")
    for path in make_figures(parser.parse_args().force):
        print(path.relative_to(DOCS.parent))
