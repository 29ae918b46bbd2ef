"""Drawing cost of ``reproduce``'s figures: every experiment's figure and eq. 16 margin figure,
drawn as a reproduction's worker draws them, against the way main ``77301f6`` drew them.

Usage:
    python benchmarks/bench_figures.py [--rounds N] [--scenarios fig7_depth_sine,...]

The experiments are run once (warm kernels; not timed). Then, per round, interleaved in this
process:

- ``fresh``: main 77301f6's way, a new figure per drawing saved by ``savefig`` (RGBA PNG,
  compression level 1, hinted text);
- ``this tree``: :func:`~hybridauv.analysis.figures.plot_experiment` and
  :func:`~hybridauv.analysis.figures.plot_stability_margin` on one
  :class:`~hybridauv.analysis.figures.FigureLayouts` for the whole round (a worker's: every
  experiment after the first of a layout reuses its blank figure).

Printed: each round's seconds, the best round of each and their ratio (this machine is
noisy: only a ratio measured in one run means anything).
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

from matplotlib import rc_context


def main() -> None:
    from hybridauv.analysis.figures import (FIGURE_DPI, FigureLayouts, experiment_figure, margin_figure,
                                            plot_experiment, plot_stability_margin)
    from hybridauv.analysis.health import unhealthy_count
    from hybridauv.analysis.outputs import experiment_health, stability_margins
    from hybridauv.scenarios.runner import RunMemo, run_scenario
    from hybridauv.scenarios.schema import load_scenario
    from hybridauv.studies.reproduction import reproduced_scenarios

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--scenarios", default=None, help="comma-separated (default: every reproduced experiment)")
    args = ap.parse_args()
    names = args.scenarios.split(",") if args.scenarios else list(reproduced_scenarios())
    memo = RunMemo()
    experiments = []
    for name in names:
        sc = load_scenario(name)
        results = run_scenario(sc, memo=memo)
        experiments.append((sc, results, stability_margins(sc, results),
                            unhealthy_count(experiment_health(sc, results))))
    n_figures = len(experiments) + sum(bool(m) for _, _, m, _ in experiments)

    def title(sc):
        return f"{sc.name}: eq. 16 force-balance margin (positive = holds)"

    def fresh(out: Path) -> None:
        with rc_context({"svg.fonttype": "none"}):
            for sc, results, margins, unhealthy in experiments:
                figs = [experiment_figure(sc, results, unhealthy)] + ([margin_figure(margins, title(sc))] if margins else [])
                for k, fig in enumerate(figs):
                    fig.savefig(out / f"{sc.name}_{k}.png", format="png", dpi=FIGURE_DPI,
                                pil_kwargs={"compress_level": 1})

    def reused(out: Path) -> None:
        layouts = FigureLayouts()
        for sc, results, margins, unhealthy in experiments:
            plot_experiment(sc, results, out / f"{sc.name}_0", ("png",), unhealthy, layouts=layouts)
            if margins:
                plot_stability_margin(margins, title(sc), out / f"{sc.name}_1", ("png",), layouts=layouts)

    ways = {"fresh (77301f6)": fresh, "this tree": reused}
    best = {name: float("inf") for name in ways}
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(args.rounds):
            for name, draw in ways.items():
                out = Path(tmp) / f"{k}-{name.split()[0]}"
                out.mkdir()
                t0 = time.perf_counter()
                draw(out)
                dt = time.perf_counter() - t0
                best[name] = min(best[name], dt)
                print(f"round {k + 1} {name}: {dt:.2f} s for {n_figures} figures (load {os.getloadavg()[0]:.2f})",
                      flush=True)
    print(f"\nbest of {args.rounds}: " + ", ".join(f"{n} {b:.2f} s" for n, b in best.items()))
    print(f"this tree / fresh: {best['this tree'] / best['fresh (77301f6)']:.2f}")


if __name__ == "__main__":
    main()
