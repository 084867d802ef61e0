"""Random small scenarios for the synthesis tests (helper module, not a test)."""

import itertools
import random

INF = float("inf")

TEMPLATES = [
    "F({x} & {act})", "GF({x} & {act})", "!{x} U {y}", "F {x} & F {y}", "G({x} -> F {y})", "FG {x}",
    "X {x}", "(!{x} U {y}) & F({z} & {act})", "G !({x} & {act})", "F({x} & X {y})", "GF {x} & GF {y}",
    "F {x} & G !{y}", "{act} U {x}",
]
CURRENT = ["F({x} & {act})", "GF {x}", "F {x} & F {y}", "G({x} -> F {y})", "GF({x} & {act})", "FG {x}",
           "F({x} & {act}) & G !({y} & {act})"]


def random_scenario(seed: int, max_regions: int = 4, subtasks=(2, 4)) -> dict:
    rng = random.Random(seed)
    n = rng.randint(2, max_regions)
    regions = [f"r{i}" for i in range(n)]
    moves = [[regions[i], regions[i + 1], round(rng.uniform(0.5, 2.0), 1)] for i in range(n - 1)]
    if n > 2 and rng.random() < 0.5:
        moves.append([regions[0], regions[-1], round(rng.uniform(0.5, 2.0), 1), {"directed": rng.random() < 0.5}])
    caps = {
        "ca": {"initial": "off", "states": {"off": [], "on": ["a"]},
               "transitions": [["off", "on", round(rng.uniform(0, 1), 1)], ["on", "off", 0.0]]},
        "cb": {"initial": "off", "states": {"off": [], "on": ["b"]},
               "transitions": [["off", "on", round(rng.uniform(0, 1), 1)],
                               ["on", "off", round(rng.uniform(0, .5), 1)]]},
    }
    robot_caps = rng.choice([["ca"], ["ca", "cb"]])

    def formula(templates=TEMPLATES):
        t = rng.choice(templates)
        return t.format(x=rng.choice(regions), y=rng.choice(regions), z=rng.choice(regions),
                        act=rng.choice(["a", "b"]) if templates is TEMPLATES else "a")

    return {
        "name": f"random{seed}",
        "cost": {"suffix_weight": rng.choice([0.0, 0.0, 0.5])},
        "workspace": {"regions": regions, "moves": moves, "stay_cost": rng.choice([0.0, 0.2])},
        "capabilities": caps,
        "robots": {"r": {"capabilities": robot_caps, "start": {"region": rng.choice(regions)},
                         "task": [formula(CURRENT) for _ in range(rng.randint(1, 2))]}},
        "new_task": {"after_steps": rng.randint(0, 3), "subtasks": [formula() for _ in range(rng.randint(*subtasks))]},
    }


def raw_robot(data, rid):
    """Robot states (region, cap states...), labels and moves, straight from the scenario dict."""
    ws = data["workspace"]
    caps = [data["capabilities"][c] for c in data["robots"][rid]["capabilities"]]
    region_moves = {r: {r: ws.get("stay_cost", 0.0)} for r in ws["regions"]}
    for mv in ws["moves"]:
        a, b, c = mv[0], mv[1], mv[2]
        directed = len(mv) > 3 and mv[3].get("directed", False)
        for x, y in [(a, b)] + ([] if directed else [(b, a)]):
            region_moves[x][y] = min(c, region_moves[x].get(y, INF))
    cap_moves = []
    for cap in caps:
        mv = {s: {s: 0.0} for s in cap["states"]}
        for x, y, c in cap.get("transitions", []):
            mv[x][y] = min(c, mv[x].get(y, INF))
        cap_moves.append(mv)
    states = list(itertools.product(ws["regions"], *[list(c["states"]) for c in caps]))

    def label(st):
        out = {st[0]}
        for cap, s in zip(caps, st[1:], strict=True):
            out |= set(cap["states"][s])
        return frozenset(out)

    def succ(st):
        rows = [region_moves[st[0]].items()] + [cm[s].items() for cm, s in zip(cap_moves, st[1:], strict=True)]
        for combo in itertools.product(*rows):
            yield tuple(x for x, _ in combo), sum(c for _, c in combo)

    return states, label, {st: dict(succ(st)) for st in states}
