"""Running the paper's allocation experiments (its Figs. 3-4): token vs exact optimum vs exhaustive baseline.

``robots``: n = 1..20 robots, 10 new sub-tasks; ``tasks``: m = 1..8 new sub-tasks, 5 robots; 30 seeded
simulations per point, each a random scenario of :mod:`generator` (random capabilities, current
tasks, start rooms, new sub-tasks).  Per point and simulation every robot's tables are synthesized
from the scenario and the three algorithms allocate over them; we record the total cost and the
computation time of each, and each robot's synthesis time (its own phase).

How the work is cut without shrinking the protocol:

- *Sharing across points.*  Robot j of simulation s is the same robot at every team size (the
  generator seeds it by (s, j)), and its tables depend only on itself and the new task, so in the
  ``robots`` sweep it is synthesized once and reused for every n ≥ j: 30 x 20 syntheses instead of
  30 x 210.  (The ``tasks`` sweep synthesizes each (s, j, m) afresh: its synthesis time per m is
  a measured quantity.)
- *Disk cache.*  Tables are cached under ``<out>/cache/`` keyed by a hash of the robot's scenario
  content (everything its synthesis reads) and of the source of the ltl, model and synthesis
  packages, so a re-run, or a run after an allocation change, skips synthesis; the cached synthesis
  time is reported as measured when it was computed.
- *Parallel workers* (``--jobs``) for synthesis and allocation; every time is measured inside its
  own worker (synthesis as the worker's CPU seconds, allocation as wall seconds).
- The exhaustive baseline is capped by ``--exhaustive-limit`` seconds per run (reported
  ``timed_out``; its cost is then the best found so far, and the cost summary of a point where any
  run timed out leaves the exhaustive cost out).  Once it times out in a simulation, the larger
  points of that simulation record it as timed out without running it (``exhaustive_skipped``):
  their search trees contain the one that exceeded the limit.
"""

from __future__ import annotations

import hashlib
import json
import math
import multiprocessing
import os
import sys
import time
from collections.abc import Callable
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from pathlib import Path
from typing import Any

from taskupdate_ros.allocation import exhaustive_allocate, optimal_allocate, team_allocate, token_allocate
from taskupdate_ros.experiments.generator import generate_scenario, single_robot_scenario
from taskupdate_ros.experiments.protocol import ALGOS, Protocol
from taskupdate_ros.experiments.report import SynthKey, SynthResult, write_outputs
from taskupdate_ros.tables import RobotTables

CACHE_VERSION = 2  # 2: synthesis seconds are CPU seconds of the worker


# --- synthesis with a disk cache ---------------------------------------------------------------------

def _code_fingerprint() -> str:
    """Hash of the sources synthesis depends on (top-level modules, ltl, model, synthesis, with their
    sub-packages): cached tables go stale when they change."""
    root = Path(__file__).resolve().parent.parent
    h = hashlib.sha256(str(CACHE_VERSION).encode())
    files = sorted(root.glob("*.py"))
    for pkg in ("ltl", "model", "synthesis"):
        files += sorted((root / pkg).rglob("*.py"))
    for f in files:
        h.update(str(f.relative_to(root)).encode())
        h.update(f.read_bytes())
    return h.hexdigest()


def default_synthesize(scenario_dict: dict[str, Any], robot: str) -> RobotTables:
    """Synthesize one robot's ζ and Γ with the synthesis layer (execution to after_steps included)."""
    from taskupdate_ros.model.scenario import scenario_from_dict
    from taskupdate_ros.synthesis import synthesize_robot

    scenario = scenario_from_dict(scenario_dict, source=str(scenario_dict.get("name", "<generated>")))
    tables, _context = synthesize_robot(scenario, robot)
    return tables


SynthFn = Callable[[dict[str, Any], str], RobotTables]


def _synth_job(args: tuple[dict[str, Any], str, str | None, str, SynthFn | None]) -> SynthResult:
    scenario_dict, robot, cache_dir, fingerprint, synth = args
    content = {k: v for k, v in scenario_dict.items() if k != "name"}
    key = hashlib.sha256((fingerprint + json.dumps(content, sort_keys=True)).encode()).hexdigest()[:32]
    path = Path(cache_dir) / f"{key}.json" if cache_dir else None
    if path is not None and path.exists():
        try:
            data = json.loads(path.read_text())
            return data["tables"], float(data["synth_seconds"]), True
        except (ValueError, KeyError, OSError):
            pass  # a broken cache entry is recomputed
    t0 = time.process_time()  # CPU: on a shared machine wall time measures the machine's load, not the code
    tables = (synth or default_synthesize)(scenario_dict, robot)
    seconds = time.process_time() - t0
    if path is not None:
        tmp = path.with_suffix(f".tmp{os.getpid()}")
        tmp.write_text(json.dumps({"robot": robot, "synth_seconds": seconds, "tables": tables.to_json()}))
        tmp.replace(path)
    return tables.to_json(), seconds, False


# --- allocation -----------------------------------------------------------------------------------------

def _alloc_one(team: list[RobotTables], limit: float, skip_exhaustive: bool) -> dict[str, Any]:
    out: dict[str, Any] = {}
    token_result: list[Any] = []

    def run_token(tl: list[RobotTables]) -> Any:
        token_result.append(token_allocate(tl))
        return token_result[0]

    def run_team(tl: list[RobotTables]) -> Any:  # the last holder has the token's result (its time counts too)
        alloc = team_allocate(tl, token_result[0])
        alloc.timings["allocation"] += token_result[0].timings["allocation"]
        return alloc

    for name, run in (("token", run_token), ("team", run_team), ("optimal", optimal_allocate),
                      ("exhaustive", lambda tl: exhaustive_allocate(tl, limit))):
        if name == "exhaustive" and skip_exhaustive:
            out.update(exhaustive_cost=math.nan, exhaustive_assigned=-1, exhaustive_time=limit,
                       exhaustive_timed_out=1, exhaustive_skipped=1)
            continue
        alloc = run(team)
        out[f"{name}_cost"] = alloc.total_cost
        out[f"{name}_assigned"] = alloc.m - len(alloc.unassigned)
        out[f"{name}_time"] = alloc.timings["allocation"]
        if name == "exhaustive":
            out["exhaustive_timed_out"] = int(alloc.timed_out)
            out["exhaustive_skipped"] = 0
    return out


def _sim_job(args: tuple[list[list[dict[str, Any]]], float]) -> list[dict[str, Any]]:
    """All points of one simulation, in increasing size: once the exhaustive baseline hits its time limit
    it is not run for the larger points of the same simulation (their search trees contain this one)."""
    teams_json, limit = args
    out, hopeless = [], False
    for team_json in teams_json:
        res = _alloc_one([RobotTables.from_json(t) for t in team_json], limit, hopeless)
        hopeless = hopeless or bool(res["exhaustive_timed_out"])
        out.append(res)
    return out



def run_experiment(proto: Protocol, out_dir: str | Path, jobs: int = 1, exhaustive_limit: float = 1.0,
                   cache_dir: str | Path | None = "", progress: bool = True, synth: SynthFn | None = None,
                   log: Callable[[str], None] | None = None) -> dict[str, Any]:
    """Run a sweep; write ``<kind>_raw.csv``, ``<kind>_summary.csv`` and the PNG plots into ``out_dir``.

    ``cache_dir``: where synthesized tables are cached (default ``<out_dir>/cache``; None: no cache).
    Returns ``{"raw": rows, "summary": rows, "files": [...], "seconds": wall time, "synthesis_seconds": ...}``.
    """
    from tqdm import tqdm

    t_start = time.perf_counter()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    if cache_dir == "":
        cache_dir = out / "cache"
    if cache_dir is not None:
        cache_dir = Path(cache_dir)
        cache_dir.mkdir(parents=True, exist_ok=True)
    fingerprint = _code_fingerprint()

    # which (sim, robot, m) syntheses are needed: robot j of a simulation once per m
    synth_keys: list[SynthKey] = []
    for sim in range(proto.sims):
        for point in proto.points:
            n, m = proto.team(point)
            synth_keys += [(sim, j, m) for j in range(1, n + 1)]
    synth_keys = list(dict.fromkeys(synth_keys))  # robots sweep: robot j once, reused for every n >= j
    jobs_in = []
    for sim, j, m in synth_keys:
        full = generate_scenario(proto.scenario_seed(sim), j, m, regions=proto.regions)
        jobs_in.append((single_robot_scenario(full, f"robot{j}"), f"robot{j}", str(cache_dir) if cache_dir else None,
                        fingerprint, synth))
    by_sim: dict[int, list[int]] = {}
    for i, (sim, _j, _m) in enumerate(synth_keys):
        by_sim.setdefault(sim, []).append(i)
    # simulation by simulation (results are written after each one), longest first inside one
    # (more capabilities, more sub-tasks) so the workers finish together
    def weight(i: int) -> tuple[int, int, int]:
        return -len(jobs_in[i][0]["robots"][jobs_in[i][1]]["capabilities"]), -synth_keys[i][2], i

    queue = [i for sim in range(proto.sims) for i in sorted(by_sim[sim], key=weight)]
    total = len(jobs_in) + proto.sims
    synthesized: dict[SynthKey, SynthResult] = {}
    sim_out: dict[int, list[dict[str, Any]]] = {}
    missing = {sim: len(idx) for sim, idx in by_sim.items()}
    state: dict[str, Any] = {"files": [], "raw": [], "summary": []}

    def sim_input(sim: int) -> tuple[list[list[dict[str, Any]]], float]:
        teams = []
        for point in proto.points:
            n, m = proto.team(point)
            teams.append([synthesized[(sim, j, m)][0] for j in range(1, n + 1)])
        return teams, exhaustive_limit

    def publish() -> None:  # write out every simulation complete so far
        state["raw"], state["summary"], state["files"] = write_outputs(proto, out, synthesized, sim_out,
                                                                        sorted(sim_out))

    # forkserver, not fork: the parent has threads (tqdm's monitor), and fork() of a threaded process
    # may deadlock the child (Python 3.12 warns about it)
    ctx = multiprocessing.get_context("forkserver")
    pool = ProcessPoolExecutor(max_workers=jobs, mp_context=ctx) if jobs > 1 else None
    t_synth = 0.0
    try:
        with tqdm(total=total, desc=f"experiment {proto.kind}", unit="job", disable=not progress,
                  file=sys.stderr, dynamic_ncols=True) as bar:
            if pool is None:
                for i in queue:
                    synthesized[synth_keys[i]] = _synth_job(jobs_in[i])
                    bar.update(1)
                    sim = synth_keys[i][0]
                    missing[sim] -= 1
                    if missing[sim] == 0:
                        sim_out[sim] = _sim_job(sim_input(sim))
                        bar.update(1)
                        publish()
                t_synth = sum(r[1] for r in synthesized.values() if not r[2])
            else:
                running: dict[Any, tuple[str, int]] = {}
                pos = 0
                ready_sims: list[int] = []
                while pos < len(queue) or running or ready_sims:
                    while ready_sims and len(running) < jobs:  # allocation of a complete simulation first
                        sim = ready_sims.pop(0)
                        running[pool.submit(_sim_job, sim_input(sim))] = ("alloc", sim)
                    while pos < len(queue) and len(running) < jobs:
                        i = queue[pos]
                        pos += 1
                        running[pool.submit(_synth_job, jobs_in[i])] = ("synth", i)
                    if not running:
                        continue
                    finished, _ = wait(list(running), return_when=FIRST_COMPLETED)
                    for fut in finished:
                        kind, x = running.pop(fut)
                        bar.update(1)
                        if kind == "synth":
                            synthesized[synth_keys[x]] = fut.result()
                            sim = synth_keys[x][0]
                            missing[sim] -= 1
                            if missing[sim] == 0:
                                ready_sims.append(sim)
                        else:
                            sim_out[x] = fut.result()
                            publish()
                t_synth = sum(r[1] for r in synthesized.values() if not r[2])
    finally:
        if pool is not None:
            pool.shutdown(cancel_futures=True)
    seconds = time.perf_counter() - t_start
    cached = sum(1 for r in synthesized.values() if r[2])
    if log:
        log(f"experiment {proto.kind}: {len(state['raw'])} allocations x {len(ALGOS)} algorithms, "
            f"{len(jobs_in)} syntheses "
            f"({cached} cached, {t_synth:.1f} s of synthesis) in {seconds:.1f} s wall, jobs={jobs}")
    return {"raw": state["raw"], "summary": state["summary"], "files": [str(f) for f in state["files"]],
            "seconds": seconds, "synthesis_seconds": t_synth, "syntheses": len(jobs_in), "cached": cached}
