"""``tpms-cosim report DIR [DIR ...] [--out FILE]``: a comparison report of finished runs."""
from __future__ import annotations

from pathlib import Path


def register(sub):
    cmd = sub.add_parser("report", help="compare finished runs or sweep folders in one HTML report")
    cmd.add_argument("folders", nargs="+", type=Path, help="run folders (summary.json) or sweep folders")
    cmd.add_argument("--out", type=Path, default=Path("results/comparison.html"), help="HTML file to write")
    cmd.set_defaults(func=command)


def command(args) -> int:
    from ..budget.compare import comparison_report

    text = comparison_report(args.folders)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    tmp = args.out.with_name(args.out.name + ".part")
    tmp.write_text(text)
    tmp.replace(args.out)
    print(f"comparison of {len(args.folders)} folder(s) written to {args.out}")
    return 0
