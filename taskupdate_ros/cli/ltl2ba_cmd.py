"""`taskupdate ltl2ba`: translate LTL formulas (Spot syntax) to state-based Büchi automata.

    taskupdate ltl2ba 'GF(room1 & scan)'                 human-readable automaton
    taskupdate ltl2ba --hoa 'F a & G !b'                  HOA v1
    taskupdate ltl2ba --dot 'a U b'                       Graphviz
    taskupdate ltl2ba --stats -F config/paper_formulas.ltl    one line per formula
    taskupdate ltl2ba --hoa -F FILE                       one HOA automaton after another (like ltl2tgba -F)

In FILE there is one formula per line; blank lines and lines starting with ``#`` are skipped.
A formula that does not parse is one line on stderr (with its column) and exit status 2; so is one whose
automaton runs over the budget (``argument 1: automaton over 100,000 states``; flags ``--max-automaton-states``...).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from taskupdate_ros import validation
from taskupdate_ros.cli.budget_args import add_budget_arguments, budget_from_args
from taskupdate_ros.errors import LTLSyntaxError, TaskUpdateError


def add_arguments(parser: argparse.ArgumentParser) -> None:
    out = parser.add_mutually_exclusive_group()
    out.add_argument("--hoa", action="store_true", help="print HOA v1 (state-based Büchi acceptance)")
    out.add_argument("--dot", action="store_true", help="print Graphviz dot")
    out.add_argument("--stats", action="store_true", help="print one line per formula: states, edges, time")
    parser.add_argument("--backend", choices=("auto", "builtin", "spot"), default="auto",
                        help="translator: Spot if 'import spot' works (auto), the built-in one, or Spot")
    parser.add_argument("-F", "--file", dest="files", action="append", default=[], metavar="FILE",
                        help="read formulas from FILE, one per line ('-' for stdin); may be repeated")
    parser.add_argument("formulas", nargs="*", metavar="FORMULA", help="LTL formula(s) in Spot syntax")
    add_budget_arguments(parser)


def _read_formulas(args: argparse.Namespace) -> list[tuple[str, str]]:
    """(formula text, where) pairs, in order: positional formulas first, then files."""
    items = [(f, f"argument {i + 1}") for i, f in enumerate(args.formulas)]
    for name in args.files:
        if name == "-":
            text = validation.decode_utf8(sys.stdin.buffer.read(validation.MAX_FILE_BYTES + 1), "<stdin>")
        else:
            text = validation.read_text(Path(name))
        for lineno, line in enumerate(text.splitlines(), 1):
            s = line.strip()
            if s and not s.startswith("#"):
                items.append((s, f"{name}:{lineno}"))
    if not items:
        raise TaskUpdateError("ltl2ba: give a FORMULA or -F FILE")
    return items


def run(args: argparse.Namespace) -> int:
    from taskupdate_ros.ltl import parse, translate

    items = _read_formulas(args)
    parsed = []
    for text, where in items:  # parse everything first: a bad line fails before any output
        try:
            parsed.append(parse(text))
        except LTLSyntaxError as exc:
            if len(items) > 1 or args.files:
                raise LTLSyntaxError(f"{exc.message} ({where})", exc.text, exc.column) from None
            raise
    out = sys.stdout
    meter = budget_from_args(args).start()
    for i, f in enumerate(parsed):
        t0 = time.perf_counter()
        with meter.section(items[i][1]):
            b = translate(f, backend=args.backend)
        ms = (time.perf_counter() - t0) * 1000
        if args.hoa:
            out.write(b.to_hoa())
        elif args.dot:
            out.write(b.to_dot())
        elif args.stats:
            out.write(f"{str(f)}\t{b.num_states} states\t{b.num_edges()} edges\t{len(b.accepting)} accepting"
                      f"\t{ms:.1f} ms\n")
        else:
            if i:
                out.write("\n")
            out.write(str(b) + "\n")
    out.flush()
    return 0
