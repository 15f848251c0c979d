"""The ``seex`` command line: ``seex <command> key=value ...``.

This module only dispatches. Each command lives with the code it drives; heavy modules are
imported inside the command so that ``seex tasks`` or ``seex --help`` start instantly.

Bad input never produces a traceback (unless ``debug=true`` is among the arguments): it prints
one line ``seex <command>: error: <problem and fix>`` and exits with status 2. A run stopped by
a signal prints one line and exits with 128 + the signal's number (143 for SIGTERM).
"""

from __future__ import annotations

import sys
from collections.abc import Callable

from seex.errors import SeexError, Stopped
from seex.options import check_once

USAGE = """usage: seex <command> [key=value ...]

commands:
  tasks                       list the tasks, their domains and expert scores
  env-preview                 write a PNG strip of frames and ground-truth masks
  pretrain                    reward-free pre-training (Hydra; -m for sweeps)
  finetune                    fine-tune a snapshot on a task with its reward (Hydra; -m for sweeps)
  eval                        evaluate any snapshot under any distractor set
  analyze separation          score the learned mask against the ground-truth agent mask
  analyze uncertainty         Table 1: ensemble uncertainty U(s+), U(s-), U(z) on collected states
  analyze ood                 normalised return under the training and a test distractor set
  analyze coverage            state-space coverage of a pre-training run vs random actions
  report                      tables, figures, index.html and summary.json from run directories
  sweep run | status          run a methods x tasks x seeds grid / show its runs' state
  demo                        the main job end to end at a CPU-friendly size
  study                       the paper's claims in miniature: grids, analyses, report (resumable)

`seex <command> --help` lists every option of a command with its help text;
`seex --version` prints the version and the machine (CPU, cores, native bf16, torch).
"""


TASKS_USAGE = """usage: seex tasks

List every task with its domain and expert score (normalised score = return / expert score).
Each is a gymnasium ID too: gymnasium.make("seex/<task>-v0") after `import seex.envs`."""


def _tasks(argv: list[str]) -> None:
    from seex.envs import EXPERT_SCORES, TASKS, domain_of

    if argv in (["-h"], ["--help"]):
        print(TASKS_USAGE)
        return
    if argv:
        raise SeexError(f"'seex tasks' takes no arguments, got {argv}")
    print(f"{'task':<26}{'domain':<11}expert score")
    for task in TASKS:
        print(f"{task:<26}{domain_of(task):<11}{EXPERT_SCORES[task]:g}")


def _env_preview(argv: list[str]) -> None:
    from seex.run.commands import env_preview

    env_preview(argv)


def _hydra(command: str) -> Callable[[list[str]], None]:
    def run(argv: list[str]) -> None:
        from seex.run.hydra_app import run_command

        run_command(command, argv)

    return run


def _analyze(argv: list[str]) -> None:
    from seex.analysis.commands import analyze

    analyze(argv)


def _report(argv: list[str]) -> None:
    from seex.analysis.commands import report_command

    report_command(argv)


def _sweep(argv: list[str]) -> None:
    from seex.run.sweep import sweep

    sweep(argv)


def _demo(argv: list[str]) -> None:
    from seex.demo import demo

    demo(argv)


def _study(argv: list[str]) -> None:
    from seex.study import study

    study(argv)


def _version() -> None:
    import json

    import torch

    from seex.machine import describe, resolve_precision, summary

    device = "cuda" if torch.cuda.is_available() else "cpu"
    info = describe(device)
    print(f"seex {info['seex']} on {summary(info)}")
    precision, reason = resolve_precision("auto", device)
    print(f"precision=auto on {device}: {precision} ({reason})")
    print(json.dumps(info))


COMMANDS: dict[str, Callable[[list[str]], None]] = {
    "tasks": _tasks,
    "env-preview": _env_preview,
    "pretrain": _hydra("pretrain"),
    "finetune": _hydra("finetune"),
    "eval": _hydra("eval"),
    "analyze": _analyze,
    "report": _report,
    "sweep": _sweep,
    "demo": _demo,
    "study": _study,
}


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``seex`` console script. Returns the exit status."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help", "help"):
        print(USAGE)
        return 0 if argv else 2
    command, rest = argv[0], argv[1:]
    if command == "--version":
        _version()
        return 0
    if command not in COMMANDS:
        print(f"seex: error: unknown command '{command}'. Valid commands: "
              f"{', '.join(COMMANDS)}", file=sys.stderr)
        return 2
    debug = any(a.lower() in ("debug=true", "debug=1") for a in rest)
    try:
        check_once(rest)
        COMMANDS[command](rest)
    except SeexError as error:
        if debug:
            raise
        print(f"seex {command}: error: {error}", file=sys.stderr)
        return 2
    except Stopped as stop:
        print(f"seex {command}: {stop}", file=sys.stderr)
        return stop.status
    except KeyboardInterrupt:
        print(f"seex {command}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # `seex tasks | head`: the reader left; not an error of ours
        sys.stderr.close()
        return 0
    return 0


if __name__ == "__main__":
    sys.exit(main())
