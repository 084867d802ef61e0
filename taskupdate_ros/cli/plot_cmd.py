"""`taskupdate plot SCENARIO --robot ID -o out.png`: original vs updated trajectory (the paper's Fig. 2).

The workspace is drawn from ``workspace.positions`` (or a networkx spring layout); the
original behaviour for the current task is orange, the updated behaviour after the new
task arrives (at the star) is blue; coloured circles mark the actions.  The updated
behaviour is the one for the sub-tasks the token allocation gives the robot (all robots
of the scenario are synthesized for that), or ``--subset``.
"""

from __future__ import annotations

import argparse
import math
import os
from pathlib import Path
from typing import TYPE_CHECKING, Any

from taskupdate_ros.errors import TaskUpdateError

if TYPE_CHECKING:
    from taskupdate_ros.model.scenario import Scenario


ACTION_COLORS = ["tab:red", "tab:green", "tab:purple", "tab:brown", "tab:pink", "tab:olive", "tab:cyan", "gold"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("scenario", help="scenario YAML file")
    parser.add_argument("--robot", required=True, metavar="ID", help="robot id in the scenario")
    parser.add_argument("-o", "--output", required=True, metavar="FILE",
                        help="output image; its suffix picks the format (png, pdf, svg, ...)")
    parser.add_argument("--subset", default=None, metavar="J,K",
                        help="sub-tasks of the updated behaviour, e.g. '0,1' ('' = current task only); "
                             "default: what the token allocation assigns to the robot")
    parser.add_argument("--allocation", default="token", choices=["token", "optimal"],
                        help="allocation used to choose the subset (default token)")


def _layout(scenario: Scenario) -> dict[str, tuple[float, float]]:
    pos = dict(scenario.workspace.positions)
    missing = [r for r in scenario.workspace.regions if r not in pos]
    if missing:
        import networkx as nx

        g: Any = nx.Graph()
        g.add_nodes_from(scenario.workspace.regions)
        g.add_weighted_edges_from((m.a, m.b, m.cost) for m in scenario.workspace.moves)
        auto = nx.spring_layout(g, seed=0, pos=pos or None, fixed=list(pos) or None)
        for r in missing:
            x, y = auto[r]
            pos[r] = (float(x), float(y))
    return pos


def check_output(path: str) -> None:
    """Before any work: a format matplotlib writes and a directory that exists and is writable."""
    from matplotlib.figure import Figure

    out = Path(path)
    formats = Figure().canvas.get_supported_filetypes()
    fmt = out.suffix.lower().lstrip(".")
    if fmt not in formats:
        raise TaskUpdateError(f"-o {path}: unknown image format {out.suffix or '(no suffix)'!r} "
                              f"(use one of {', '.join('.' + f for f in sorted(formats))})")
    parent = out.parent if str(out.parent) else Path(".")
    if not parent.is_dir():
        raise TaskUpdateError(f"-o {path}: directory {parent} does not exist")
    if not os.access(parent, os.W_OK) or out.is_dir():
        raise TaskUpdateError(f"-o {path}: cannot write there")


def parse_subset(text: str, m: int) -> frozenset[int]:
    """``--subset '0,2'`` for a new task of ``m`` sub-tasks; one line naming the flag on bad input."""
    from taskupdate_ros.tables import parse_subset_key

    try:
        subset = parse_subset_key(text)
    except ValueError:
        raise TaskUpdateError(f"--subset {text!r}: expected sub-task indices separated by commas, e.g. '0,1' "
                              "('' = the current task only)") from None
    bad = sorted(j for j in subset if j >= m)
    if bad:
        raise TaskUpdateError(f"--subset {text!r}: no sub-task {bad[0]} (the new task has {m}: 0..{m - 1})")
    return subset


def choose_subset(scenario: Scenario, robot: str, algorithm: str = "token") -> frozenset[int]:
    """The sub-tasks the allocation assigns to ``robot`` (synthesizing every robot)."""
    from taskupdate_ros.allocation import allocate
    from taskupdate_ros.synthesis import synthesize_robot

    tables = [synthesize_robot(scenario, r)[0] for r in scenario.robot_ids]
    alloc = allocate(tables, algorithm)
    return frozenset(alloc.assignments.get(robot, []))


def run(args: argparse.Namespace) -> int:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D

    from taskupdate_ros.model.scenario import load_scenario
    from taskupdate_ros.synthesis import synthesize_robot
    from taskupdate_ros.tables import subset_key

    check_output(args.output)
    scenario = load_scenario(args.scenario)
    scenario.robot_model(args.robot)
    if args.subset is not None:
        parse_subset(args.subset, len(scenario.new_task.subtasks))
    tables, ctx = synthesize_robot(scenario, args.robot)
    if ctx.original_plan is None or ctx.exec_state is None:  # both or neither (synthesis.api)
        raise TaskUpdateError(f"robot {args.robot!r}: no behaviour satisfies its current task; nothing to plot")
    if args.subset is not None:
        subset = parse_subset(args.subset, len(scenario.new_task.subtasks))
    else:
        subset = choose_subset(scenario, args.robot, args.allocation)
    new_plan = tables.behaviors.get(frozenset(subset))
    if new_plan is None:
        raise TaskUpdateError(f"robot {args.robot!r}: sub-tasks {{{subset_key(subset)}}} are infeasible for it")

    pos = _layout(scenario)
    model = ctx.model
    k = ctx.exec_state.step
    orig = ctx.original_plan
    n_orig = max(len(orig.prefix) + len(orig.cycle) + 1, k + 1)
    orig_states = [orig.step_at(t).state for t in range(n_orig)]
    upd_states = [new_plan.step_at(t).state for t in range(len(new_plan.prefix) + len(new_plan.cycle) + 1)]

    fig, ax = plt.subplots(figsize=(7.5, 6))
    for mv in scenario.workspace.moves:
        (x1, y1), (x2, y2) = pos[mv.a], pos[mv.b]
        ax.plot([x1, x2], [y1, y2], color="0.75", lw=6, zorder=1, solid_capstyle="round")
        ax.text((x1 + x2) / 2, (y1 + y2) / 2, f"{mv.cost:g}", fontsize=8, color="0.35", ha="center", va="center",
                bbox={"boxstyle": "round,pad=0.15", "fc": "white", "ec": "none", "alpha": 0.8}, zorder=2)
    for r in scenario.workspace.regions:
        x, y = pos[r]
        ax.add_patch(plt.Circle((x, y), 0.22, fc="whitesmoke", ec="0.3", lw=1.2, zorder=3))
        ax.text(x, y + 0.3, r, ha="center", va="bottom", fontsize=10, weight="bold", zorder=6)

    def offset(r: str, dx: float, dy: float) -> tuple[float, float]:
        x, y = pos[r]
        return x + dx, y + dy

    def draw_path(states: list[Any], color: str, d: float, rad: float) -> None:
        for a, b in zip(states, states[1:], strict=False):
            ra, rb = model.region(a), model.region(b)
            if ra == rb:
                continue
            ax.annotate("", xy=offset(rb, d, d), xytext=offset(ra, d, d), zorder=4,
                        arrowprops={"arrowstyle": "-|>", "color": color, "lw": 2.2, "shrinkA": 9, "shrinkB": 9,
                                    "connectionstyle": f"arc3,rad={rad}"})

    draw_path(orig_states, "tab:orange", -0.05, 0.12)
    draw_path(upd_states, "tab:blue", 0.05, -0.12)

    actions = sorted({a for s in orig_states + upd_states for a in model.actions(s)})
    colors = {a: ACTION_COLORS[i % len(ACTION_COLORS)] for i, a in enumerate(actions)}

    def mark_actions(states: list[int], d: float, start_index: int) -> None:
        """One circle per (region, action) of a trajectory, labelled with the steps it happens at."""
        where: dict[tuple[str, str], list[int]] = {}
        for t, s in enumerate(states):
            for a in model.actions(s):
                where.setdefault((model.region(s), a), []).append(start_index + t)
        count: dict[str, int] = {}
        for (r, a), steps in where.items():
            n = count.get(r, 0)
            count[r] = n + 1
            ang = (math.pi / 2 + math.pi / 5 * (n + 0.5)) if d < 0 else (math.pi / 2 - math.pi / 5 * (n + 0.5))
            x, y = offset(r, 0.13 * math.cos(ang), 0.13 * math.sin(ang))
            ax.add_patch(plt.Circle((x, y), 0.05, fc=colors[a], ec="black", lw=0.6, zorder=7))
            text = ",".join(map(str, steps[:3])) + ("…" if len(steps) > 3 else "")
            tx, ty = x + 0.08 * math.cos(ang), y + 0.08 * math.sin(ang)
            ax.text(tx, ty, text, fontsize=6, zorder=8, ha="left" if math.cos(ang) > 0 else "right",
                    va="bottom" if math.sin(ang) > 0 else "top", color="tab:blue" if d > 0 else "tab:orange")

    mark_actions(orig_states, -0.05, 0)
    mark_actions(upd_states, 0.05, k)
    start_region = model.region(orig_states[0])
    sx, sy = pos[start_region]
    ax.text(sx - 0.27, sy, "start", ha="right", va="center", fontsize=8, color="tab:orange")
    star = model.region(ctx.exec_state.robot_state)
    ax.plot(*pos[star], marker="*", ms=22, color="gold", mec="black", zorder=9)

    handles = [Line2D([], [], color="tab:orange", lw=2.2, label="original behaviour (current task)"),
               Line2D([], [], color="tab:blue", lw=2.2,
                      label=f"updated behaviour (+ sub-tasks {{{subset_key(subset)}}})"),
               Line2D([], [], marker="*", ms=14, color="gold", mec="black", ls="", label=f"new task (step {k})")]
    handles += [Line2D([], [], marker="o", ms=7, color=colors[a], mec="black", ls="", label=a) for a in actions]
    ax.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, -0.02), ncol=2, fontsize=8, frameon=False)
    xs = [p[0] for p in pos.values()]
    ys = [p[1] for p in pos.values()]
    ax.set_xlim(min(xs) - 0.6, max(xs) + 0.6)
    ax.set_ylim(min(ys) - 0.6, max(ys) + 0.7)
    ax.set_aspect("equal")
    ax.axis("off")
    ax.set_title(f"{scenario.name}: {args.robot}, cost {orig.cost:.3g} -> {new_plan.cost:.3g} "
                 f"(remaining {tables.cost(()):.3g} before the update)", fontsize=10)
    fig.tight_layout()
    fig.savefig(args.output, dpi=130)
    plt.close(fig)
    print(f"wrote {args.output}")
    return 0
