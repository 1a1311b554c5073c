"""`chameleon figures`: measure the figures the docs state into docs/results.json (and
render docs/results.md), or `--check` that the docs quote that file."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from cli.main import CliError
from cli.sim_options import HelpFormatter


def register(sub: argparse._SubParsersAction) -> None:
    from evaluation.measurements import GROUPS

    p = sub.add_parser(
        "figures",
        help="measure the figures the docs state into docs/results.json, or check the docs",
        description=(
            "Run the measuring commands of each group (the product's own commands, as a user "
            "runs them) and write docs/results.json, stamped with the commit, the machine "
            "and its load, and each figure's realism profile and command; docs/results.md is "
            "rendered from it. --check says where README.md or docs/ state a figure that is "
            "not the file's."
        ),
        formatter_class=HelpFormatter,
    )
    p.add_argument(
        "--group",
        action="append",
        choices=sorted(GROUPS),
        help="measure only this group (repeatable; the other groups are kept as they are)",
    )
    p.add_argument("--quick", action="store_true", help="short runs (CI): not for publishing")
    p.add_argument(
        "--root", default=".", help="the repository whose docs/results.json is written or checked"
    )
    p.add_argument("--check", action="store_true", help="check the docs against the file only")
    p.add_argument(
        "--requote",
        action="store_true",
        help="rewrite the figures README.md and docs/ quote (<!--fig NAME-->) from the file",
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from evaluation.measurements import GROUPS
    from evaluation.results import (
        RESULTS_JSON,
        RESULTS_MD,
        check_docs,
        put_group,
        read_results,
        requote_docs,
        stamp,
        write_results,
    )

    root = Path(args.root)
    if not root.is_dir():
        raise CliError(f"--root {root}: no such directory")
    try:
        doc = read_results(root / RESULTS_JSON)
    except (ValueError, OSError) as exc:
        raise CliError(f"{root / RESULTS_JSON}: {exc}; remove it to measure anew") from None
    # every page but docs/results.md, which is the file's own rendering
    docs = [root / "README.md", *sorted((root / "docs").rglob("*.md"))]
    docs = [p for p in docs if p != root / RESULTS_MD and p.is_file()]
    if args.requote:
        for p in requote_docs(docs, doc):
            print(f"requoted {p}")
        return 0
    if args.check:
        problems = check_docs(docs, doc)
        for p in problems:
            print(f"  {p}", file=sys.stderr)
        if problems:
            print(f"{len(problems)} figure problem(s)", file=sys.stderr)
            return 1
        print(f"every figure in {len(docs)} pages quotes {root / RESULTS_JSON}")
        return 0
    for group in args.group or sorted(GROUPS):
        s = stamp()
        figures = GROUPS[group](
            quick=args.quick, progress=lambda m: print(m, file=sys.stderr, flush=True)
        )
        doc = put_group(doc, group, figures, {**s, "quick": bool(args.quick)})
    j, m = write_results(root, doc)
    print(f"wrote {j} and {m}")
    return 0
