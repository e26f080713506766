"""`semnav soak`: the reliability suite (semnav.soak.suite), RELIABILITY.md's promises measured on
real processes over Zenoh on loopback; prints the table and exits 1 if any measured row fails.

    semnav soak                    # short (CI, `make reliability`): 0.5 min of floods and fuzz
    semnav soak --minutes 10       # issue 21's 10 minutes of driving under floods and fuzz
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def register(sub: argparse._SubParsersAction) -> None:
    from semnav.soak.suite import RSS_CEILING_MB

    p = sub.add_parser("soak", help="the reliability suite: every promise over Zenoh on loopback")
    p.add_argument("--minutes", type=float, default=0.5, help="length of the flood and fuzz soak")
    p.add_argument(
        "--workdir",
        default=None,
        help="keep the recordings and logs here (default: a temp dir, removed after)",
    )
    p.add_argument("--no-acl", action="store_true", help="skip the access-control runtime")
    p.add_argument(
        "--rss-ceiling-mb", type=float, default=RSS_CEILING_MB, help="the runtime's resident memory bound"
    )
    p.add_argument("--markdown", default=None, metavar="PATH", help="also write the table here")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from semnav.soak.suite import Soak, table

    soak = Soak(
        minutes=args.minutes,
        workdir=Path(args.workdir) if args.workdir else None,
        acl=not args.no_acl,
        rss_ceiling_mb=args.rss_ceiling_mb,
    )
    rows = soak.run_all()
    text = table(rows)
    print(text, flush=True)
    if args.markdown:
        Path(args.markdown).write_text(table(rows, with_tests=True) + "\n")
    failed = [r for r in rows if r.ok is False]
    print(
        f"{len(rows) - len(failed)} of {len(rows)} rows pass or are test-only; {len(failed)} fail",
        file=sys.stderr,
    )
    return 1 if failed else 0
