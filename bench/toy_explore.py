"""The toy tasks' grid measures under scripted policies (seconds; deterministic on any machine).

For ``toy_reach`` and ``toy_explore``, 30 episodes each of uniform random actions (clipping and
reflecting walls) and of the scripted explorer that heads for one random target after another
(:func:`seex.analysis.coverage.scripted_coverage`): the share of the 20 × 20 grid visited,
the share of episodes reaching the far corner's quarter, the grid's visit entropy and the
share of steps at a wall. Prints the table of docs/environments.md.

    python bench/toy_explore.py
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--episodes", type=int, default=30)
    parser.add_argument("--out", type=Path, default=HERE / "results" / "toy_explore.json")
    args = parser.parse_args(argv)
    sys.path.insert(0, str(HERE))
    from timing import machine

    from seex.analysis.coverage import scripted_coverage

    found = {task: scripted_coverage(task, args.episodes) for task in ("toy_reach", "toy_explore")}
    print("| task | 30 episodes of | grid coverage | far corner's quarter reached | grid entropy "
          "(max ln 400 = 5.99) | steps at a wall |\n|---|---|---|---|---|---|")
    for task, rows in found.items():
        for name, row in rows.items():
            far = "—" if row["far_quarter"] is None else f"{row['far_quarter']:.2f}"
            print(f"| `{task}` | {name} | {row['grid_coverage']:.2f} | {far} | "
                  f"{row['grid_entropy']:.2f} | {row['wall_share']:.2f} |")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps({"machine": {**machine(), "torch_threads": 1},
                                    "episodes": args.episodes, "tasks": found}, indent=1))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
