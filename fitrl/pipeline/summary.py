"""What ``fitrl run`` prints at the end: the results table, each stage's wall-clock and peak RSS, and
where the report, the figures and the offline wandb runs are."""

from __future__ import annotations

from pathlib import Path

from fitrl.pipeline.stages import STAGES

__all__ = ["print_summary", "summary_lines"]


def summary_lines(result: dict) -> list[str]:
    """The summary of a :func:`~fitrl.pipeline.run.run_pipeline` result, as lines."""
    from fitrl.report.build import summary_table

    root = Path(result["root"])
    lines = [summary_table(root), "", f"{'stage':<10} {'seconds':>8} {'peak RSS MiB':>13}"]
    for s in STAGES:
        d = result["stages"].get(s, {})
        lines.append(f"{s:<10} {d.get('seconds', float('nan')):>8.1f} {d.get('peak_rss_mib', float('nan')):>13.1f}")
    lines += ["", f"report:  {root / 'report' / 'report.md'}", f"figures: {root / 'report'}/*.png"]
    wandb = sorted(root.glob("**/wandb/offline-run-*"))
    if wandb:
        lines.append(f"wandb:   {wandb[0].parent} ({len(wandb)} offline runs; upload with `wandb sync`)")
    return lines


def print_summary(result: dict) -> None:
    """Print :func:`summary_lines` (stdout)."""
    print("\n".join(summary_lines(result)))
