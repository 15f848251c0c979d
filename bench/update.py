"""Milliseconds per update of every agent, split into parts, and their ratios (not a test).

For each preset, builds every agent, warms each up, then times full updates (``Agent.update``
itself, its three phases timed from outside) on a synthetic replay batch of the preset's size,
the agents taking turns update by update (the machine's speed drifts by ±15 % over a minute
here; timed one after the other, two agents' ratio swung by 0.3×). Reports per agent the median
over repeats, the peak memory, and ratios measured in the same process:

* ``seex_over_dreamer``: SeeX's pre-training update (``reward="intrinsic"``: separated world
  model + disagreement heads + behaviour on their reward) over Dreamer's update (one-branch world
  model + behaviour on the reward head, ``reward="extrinsic"``: Dreamer has no intrinsic
  module);
* ``seex_over_dreamer_same_reward``: both with ``reward="extrinsic"`` (the fine-tuning update),
  i.e. the cost of the second branch and the mask alone;
* ``seex_over_plan2explore``: both pre-training with the same disagreement exploration on a
  one- vs a two-branch world model;
* ``intrinsic_k10_over_k5``: the intrinsic part of SeeX with K = 10 heads over K = 5
  (``ms_intrinsic + ms_intrinsic_reward``: training the heads on replay plus labelling the
  imagined transitions; the backward pass of that label belongs to the actor's loss and stays
  in ``ms_behavior``); ``update_k10_over_k5``: the whole update;
* ``plan2explore_over_reference`` (with its world-model and behaviour phases,
  ``..._world_model``, ``..._behavior``), ``seex_over_reference``, ``dreamer_over_reference``:
  seex's update over the reference's (URLB-pixels, mazpie/mastering-urlb) with ``--reference
  DIR``, a checkout of it. That adds the row ``reference:plan2explore`` (``reference:dreamer``
  can be named as an agent): the reference's own ``agent.update``, built at the preset's sizes
  by ``bench/parity.py`` (:func:`parity.reference_agent`, fp32) and fed the same synthetic
  batch in its layout, timed by the same code, its phases its ``wm.update``,
  ``update_disagreement``, ``_task_behavior.update`` and ``compute_intr_reward``.

An agent is ``NAME[:REWARD][@KEY=VALUE...]``: the reward of the update (default: intrinsic if
the agent has an intrinsic module, else extrinsic) and config overrides of that agent alone
(``seex@intrinsic.heads=10``); ``all`` stands for every agent of seex. Skill agents (DIAYN,
APS) get a ``skill`` entry in the batch as the training loop stores it (resampled every
``skill_every`` steps, :meth:`Agent.random_extras`).

    python bench/update.py --presets small paper --agents seex dreamer --repeats 5
    python bench/update.py --presets small --agents seex,dreamer     # commas work too
    python bench/update.py --presets small --agents all seex@intrinsic.heads=10
    python bench/update.py --presets paper --repeats 1 --merge  # keep the other presets' rows
    python bench/update.py --presets small --rounds 3  # fresh agents 3 times, medians
    python bench/update.py --presets paper --agents plan2explore seex \
        --reference ../mastering-urlb --repeats 1 --warmup 1 --no-peak  # against URLB-pixels

Writes ``bench/results/update.json``:
``{"machine": ..., "results": {PRESET: {AGENT: {"ms_per_update", "ms_world_model",
"ms_intrinsic", "ms_intrinsic_reward", "ms_behavior", "peak_mb", ...}}},
"seex_over_dreamer": {PRESET: ratio}, "intrinsic_k10_over_k5": {PRESET: ratio}, ...}``
(one top-level entry per ratio of :data:`RATIOS`, with the presets that had both agents; with
``--rounds N > 1`` also ``<ratio>_rounds``: that ratio in each round, sorted).
``ms_intrinsic_reward`` (the forward pass of the intrinsic reward in imagination) is part of
``ms_behavior``; the other phases add up to ``ms_per_update`` but for the metrics' sync.

Peak memory is measured per agent, alone, in a fresh process of its own before the timed rounds
(built, ``max(1, --warmup)`` updates; ``bench/peak.py``): on CPU the peak resident set
``VmHWM``, so it includes the process's baseline (torch itself, a few hundred MiB) plus that
agent, its batch and its updates; on CUDA it is the allocator's peak for that agent.
``--no-peak`` skips it (``peak_mb`` is then ``null``).
"""

from __future__ import annotations

import argparse
import contextlib
import functools
import io
import json
import multiprocessing
import statistics
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np
import peak
import torch
from timing import machine

from seex.agent import agent_names, load_agent_config, make_agent

ACTIONS = 6  # walker's action size
DEFAULT_AGENTS = ["seex", "dreamer", "seex:extrinsic", "plan2explore"]
K10 = "seex@intrinsic.heads=10"
REFERENCE = "reference"  # the agent spec reference:METHOD (METHOD: plan2explore or dreamer)


def parse(argv: list[str] | None = None) -> argparse.Namespace:
    """Command-line options."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--presets", nargs="+", default=["small"], help="presets to time")
    parser.add_argument("--agents", nargs="+", default=DEFAULT_AGENTS,
                        help="agents NAME[:REWARD][@KEY=VALUE...] (default reward: intrinsic "
                             "if the agent has one, else extrinsic); 'all' = every agent")
    parser.add_argument("--device", default="cpu", help="torch device")
    parser.add_argument("--repeats", type=int, default=5, help="timed updates (median)")
    parser.add_argument("--warmup", type=int, default=2, help="untimed updates first")
    parser.add_argument("--rounds", type=int, default=1,
                        help="time the agents this many times, fresh agents each round, and "
                             "report per-agent medians over rounds and each round's ratios")
    parser.add_argument("--threads", type=int, default=2, help="torch CPU threads")
    parser.add_argument("--out", default="bench/results/update.json", help="JSON output")
    parser.add_argument("--reference", type=Path, default=None,
                        help="a checkout of mazpie/mastering-urlb (URLB-pixels): adds the row "
                             "reference:plan2explore, its own update, and the ratios of seex's "
                             "updates over it")
    parser.add_argument("--peak", action=argparse.BooleanOptionalAction, default=True,
                        help="measure each agent's peak memory in a fresh process first")
    parser.add_argument("--merge", action="store_true",
                        help="keep the presets of an existing --out file (same machine) that "
                             "this run does not time")
    parser.add_argument("overrides", nargs="*", help="config overrides key=value of every agent")
    args = parser.parse_args(argv)
    args.presets = [p for value in args.presets for p in value.split(",") if p]
    agents = [a for value in args.agents for a in value.split(",") if a]
    args.agents = list(dict.fromkeys(
        expanded for a in agents for expanded in (agent_names() if a == "all" else [a])))
    references = [a for a in args.agents if parse_spec(a)[0] == REFERENCE]
    if references and args.reference is None:
        parser.error(f"{references[0]} needs --reference DIR")
    if args.reference is not None and not references:
        args.agents.append(f"{REFERENCE}:plan2explore")
    return args


def parse_spec(spec: str) -> tuple[str, str, list[str]]:
    """``NAME[:REWARD][@KEY=VALUE...]`` → ``(name, reward or "", overrides)``."""
    head, *overrides = spec.split("@")
    name, _, reward = head.partition(":")
    return name, reward, overrides


def synthetic_batch(agent, size: int, length: int) -> dict[str, torch.Tensor]:
    """A replay batch ``[B, T, ...]`` of random images (the agent's ``world_model.image_size``;
    64 for the reference) and actions, plus, for skill agents, the skills the loop stores with
    each step (:meth:`Agent.random_extras`, one call a step; none for the reference)."""
    is_first = torch.zeros(size, length, dtype=torch.bool)
    is_first[:, 0] = True
    side = 64 if isinstance(agent, Reference) else agent.config.world_model.image_size
    batch = {"image": torch.randint(0, 256, (size, length, side, side, 3), dtype=torch.uint8),
             "action": torch.rand(size, length, agent.action_size) * 2 - 1,
             "reward": torch.rand(size, length), "is_first": is_first,
             "is_terminal": torch.zeros(size, length, dtype=torch.bool)}
    if isinstance(agent, Reference):
        return batch
    steps = [agent.random_extras(size) for _ in range(length)]
    for key in steps[0]:
        batch[key] = torch.as_tensor(np.stack([s[key] for s in steps], 1))
    return batch


class Stopwatch:
    """Accumulates wall-clock seconds per named phase (synchronising CUDA around each)."""

    def __init__(self, device: torch.device):
        self.device, self.seconds = device, {}

    @contextlib.contextmanager
    def phase(self, name: str):
        """Time the block into ``seconds[name]``."""
        self.sync()
        start = time.perf_counter()
        yield
        self.sync()
        self.seconds[name] = self.seconds.get(name, 0.0) + time.perf_counter() - start

    def timed(self, name: str, function):
        """``function``, timed into ``seconds[name]`` at every call."""
        @functools.wraps(function)
        def wrapper(*args, **kwargs):
            with self.phase(name):
                return function(*args, **kwargs)
        return wrapper

    def sync(self) -> None:
        """Wait for queued GPU work."""
        if self.device.type == "cuda":
            torch.cuda.synchronize(self.device)


#: Agent methods timed as the phases of ``Agent.update`` (phase name: attribute).
PHASES = {"world_model": "train_world_model", "intrinsic": "train_intrinsic",
          "behavior": "train_behavior"}


class Reference:
    """The reference's agent (URLB-pixels' ``Plan2Explore`` or ``DreamerAgent``, built by
    :func:`parity.reference_agent`) behind what :func:`timed_update` calls: ``update(batch,
    reward)`` on a seex batch (converted by :func:`parity.reference_batch` before the clock
    starts, in :func:`build`) and the methods that are its phases."""

    precision = "fp32"  # the reference's precision 32 (its 16 is CUDA autocast)

    def __init__(self, agent, action_size: int = ACTIONS):
        self.agent, self.action_size = agent, action_size
        self.device, self.updates = torch.device("cpu"), 0

    def update(self, batch: dict[str, torch.Tensor], reward: str) -> None:
        """One update of the reference (its reward is its method's: intrinsic for
        Plan2Explore, the reward head for Dreamer), its prints silenced."""
        with contextlib.redirect_stdout(io.StringIO()), warnings.catch_warnings():
            warnings.simplefilter("ignore", FutureWarning)  # its torch.cuda.amp calls
            self.agent.update(batch, self.updates)
        self.updates += 1

    def phases(self) -> list[tuple[object, str, str]]:
        """``(owner, method, phase)`` of the reference's world model, heads, behaviour and
        intrinsic reward (those its method has)."""
        agent = self.agent
        found = [(agent.wm, "update", "world_model"),
                 (agent._task_behavior, "update", "behavior")]
        if hasattr(agent, "update_disagreement"):
            found += [(agent, "update_disagreement", "intrinsic"),
                      (agent, "compute_intr_reward", "intrinsic_reward")]
        return found


def phases(agent) -> list[tuple[object, str, str]]:
    """``(owner, method, phase)`` timed in ``agent``'s update: :data:`PHASES` and its intrinsic
    reward's labelling (the reference's: :meth:`Reference.phases`)."""
    if isinstance(agent, Reference):
        return agent.phases()
    targets = [(agent, attribute, name) for name, attribute in PHASES.items()]
    if agent.intrinsic is not None:
        targets.append((agent.intrinsic, "reward", "intrinsic_reward"))
    return targets


@contextlib.contextmanager
def instrumented(agent, watch, targets: list[tuple[object, str, str]] | None = None):
    """While inside, ``agent``'s phases (and its intrinsic reward's labelling) are timed by
    ``watch`` (anything with :meth:`Stopwatch.timed`); ``targets``: other ``(owner, method,
    phase)`` to time instead of :func:`phases`."""
    targets = phases(agent) if targets is None else targets
    for owner, attribute, name in targets:
        object.__setattr__(owner, attribute, watch.timed(name, getattr(owner, attribute)))
    try:
        yield
    finally:
        for owner, attribute, _ in targets:
            object.__delattr__(owner, attribute)


def timed_update(agent, batch: dict[str, torch.Tensor], reward: str) -> dict[str, float]:
    """One ``agent.update`` update, timed; ms per phase and in total (0 for a phase not run)."""
    watch = Stopwatch(agent.device)
    with instrumented(agent, watch), watch.phase("total"):
        agent.update(batch, reward=reward)
    names = ("total", *PHASES, "intrinsic_reward")
    return {name: 1000 * watch.seconds.get(name, 0.0) for name in names}


def build(preset: str, spec: str, args: argparse.Namespace):
    """``(agent, batch, reward, config, overrides)`` of one agent spec at one preset."""
    name, reward, overrides = parse_spec(spec)
    if name == REFERENCE:
        return build_reference(preset, reward, overrides, args)
    config = load_agent_config(preset, name, "walker", [*args.overrides, *overrides])
    torch.manual_seed(0)
    agent = make_agent(config, ACTIONS, args.device)
    reward = reward or ("extrinsic" if agent.intrinsic is None else "intrinsic")
    batch = synthetic_batch(agent, config.batch_size, config.batch_length)
    return agent, batch, reward, config, overrides


def build_reference(preset: str, method: str, overrides: list[str], args: argparse.Namespace):
    """:func:`build` of ``reference:METHOD``: the reference's agent at the sizes of seex's
    ``METHOD`` config (fp32, on the CPU) and the synthetic batch in its layout. The checkout is
    prepared once per process into ``args.reference_scratch`` (or a new scratch folder)."""
    import parity  # bench/parity.py: needs omegaconf, and the reference only here

    if args.device != "cpu":
        raise SystemExit("the reference runs on the CPU here (bench/parity.py)")
    config = load_agent_config(preset, method, "walker",
                               [*args.overrides, *overrides, "precision=fp32"])
    if getattr(args, "reference_scratch", None) is None:
        args.reference_scratch = parity.prepare_reference(args.reference)
    modules = parity.import_reference(args.reference_scratch)
    cfg, settings = parity.reference_config(modules.scratch, config, method)
    torch.manual_seed(0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FutureWarning)
        agent = Reference(parity.build_reference(modules, cfg, settings, method, ACTIONS))
    batch = parity.reference_batch(synthetic_batch(agent, config.batch_size,
                                                   config.batch_length))
    reward = "intrinsic" if method == "plan2explore" else "extrinsic"
    return agent, batch, reward, config, overrides


def peak_memory(preset: str, spec: str, args: argparse.Namespace) -> tuple[float, str]:
    """Peak memory (MiB) of one agent in a fresh process of its own (spawned): the agent built
    and ``max(1, --warmup)`` updates, as in a training process. In this process the heap kept
    from the agents before (``seex.memory``) would count towards the next one."""
    context = multiprocessing.get_context("spawn")
    with context.Pool(1) as pool:
        return pool.apply(_peak_here, (preset, spec, args))


def _peak_here(preset: str, spec: str, args: argparse.Namespace) -> tuple[float, str]:
    """:func:`peak_memory`'s child: build, update, read the process's peak."""
    torch.set_num_threads(args.threads)
    source = peak.reset(args.device)
    agent, batch, reward, *_ = build(preset, spec, args)
    for _ in range(max(1, args.warmup)):
        timed_update(agent, batch, reward)
    return peak.peak_mb(args.device), source


def measure_round(preset: str, specs: list[str], args: argparse.Namespace,
                  peaks: dict[str, tuple[float, str]]) -> dict[str, dict]:
    """One round: every agent built and warmed up, then their timed updates in turn (agent 1,
    agent 2, …, agent 1, …, the first place rotating) so that the machine's drift hits every
    agent alike; median phase times per agent, with the peak memory measured for it alone
    (``peaks``)."""
    built = {spec: build(preset, spec, args) for spec in specs}
    for agent, batch, reward, *_ in built.values():
        for _ in range(args.warmup):
            timed_update(agent, batch, reward)
    runs: dict[str, list[dict]] = {spec: [] for spec in specs}
    order = list(built.items())
    for repeat in range(args.repeats):  # who goes first rotates: two identical agents were
        turn = repeat % len(order)      # 7-13 % apart when the same one always went first
        for spec, (agent, batch, reward, *_) in order[turn:] + order[:turn]:
            runs[spec].append(timed_update(agent, batch, reward))
    rows = {}
    for spec, (agent, _, reward, config, overrides) in built.items():
        median = {key: statistics.median(run[key] for run in runs[spec])
                  for key in runs[spec][0]}
        rows[spec] = {
            "ms_per_update": median["total"],
            **{f"ms_{key}": value for key, value in median.items() if key != "total"},
            "peak_mb": peaks[spec][0], "peak_source": peaks[spec][1],
            "precision": agent.precision, "batch": [config.batch_size, config.batch_length],
            "reward": reward, "overrides": overrides, "repeats": args.repeats,
            "warmup": args.warmup}
    del built
    return rows


RATIOS = {  # name: (numerator, denominator, the timings compared)
    "seex_over_dreamer": ("seex", "dreamer", ("ms_per_update",)),  # each agent's own update
    "seex_over_dreamer_same_reward": ("seex:extrinsic", "dreamer", ("ms_per_update",)),
    "seex_over_plan2explore": ("seex", "plan2explore", ("ms_per_update",)),
    "intrinsic_k10_over_k5": (K10, "seex", ("ms_intrinsic", "ms_intrinsic_reward")),
    "update_k10_over_k5": (K10, "seex", ("ms_per_update",)),
    # the default precision (auto) against fp32 and bf16 given: auto's choice, measured
    "seex_default_over_fp32": ("seex", "seex@precision=fp32", ("ms_per_update",)),
    "seex_default_over_bf16": ("seex", "seex@precision=bf16", ("ms_per_update",)),
    "seex_bf16_over_fp32": ("seex@precision=bf16", "seex@precision=fp32", ("ms_per_update",)),
    "dreamer_bf16_over_fp32": ("dreamer@precision=bf16", "dreamer@precision=fp32",
                               ("ms_per_update",)),
    # seex against the reference's own update (--reference): both fp32 on a CPU
    "plan2explore_over_reference": ("plan2explore", "reference:plan2explore",
                                    ("ms_per_update",)),
    "plan2explore_over_reference_world_model": ("plan2explore", "reference:plan2explore",
                                                ("ms_world_model",)),
    "plan2explore_over_reference_behavior": ("plan2explore", "reference:plan2explore",
                                             ("ms_behavior",)),
    "seex_over_reference": ("seex", "reference:plan2explore", ("ms_per_update",)),
    "dreamer_over_reference": ("dreamer", "reference:dreamer", ("ms_per_update",)),
}


def ratios(results: dict[str, dict[str, dict]]) -> dict[str, dict[str, float]]:
    """Every ratio of :data:`RATIOS` by preset, where the preset has both agents."""
    out: dict[str, dict[str, float]] = {label: {} for label in RATIOS}
    for label, (top, bottom, keys) in RATIOS.items():
        for preset, rows in results.items():
            if top in rows and bottom in rows:
                out[label][preset] = (sum(rows[top][k] for k in keys)
                                      / sum(rows[bottom][k] for k in keys))
    return out


def previous_results(path: Path, where: str) -> dict[str, dict[str, dict]]:
    """The results of an earlier run written to ``path`` on the same machine, else none."""
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError):
        return {}
    if data.get("machine") != where:
        print(f"not merging {path}: it was measured on {data.get('machine')!r}")
        return {}
    return data.get("results", {})


def main(argv: list[str] | None = None) -> dict:
    """Time every (preset, agent), print a table and the ratios, write JSON; returns it."""
    args = parse(argv)
    torch.set_num_threads(args.threads)
    where, out = machine(args.device), Path(args.out)
    results = previous_results(out, where) if args.merge else {}
    if args.reference is not None:  # one scratch copy for this process and its children
        args.reference_scratch = Path(tempfile.mkdtemp(prefix="mastering-urlb-"))
        import parity
        parity.prepare_reference(args.reference, args.reference_scratch)
    print(f"{'preset':<7}{'agent':<26}{'ms/update':>10}{'wm':>9}{'intr':>8}{'reward':>8}"
          f"{'behav':>9}{'peak MB':>9}")
    spread: dict[str, dict[str, list[float]]] = {label: {} for label in RATIOS}
    for preset in args.presets:
        peaks = {spec: peak_memory(preset, spec, args) if args.peak else (None, "not measured")
                 for spec in args.agents}
        rounds: list[dict[str, dict]] = []
        for index in range(args.rounds):
            rounds.append(measure_round(preset, args.agents, args, peaks))
            for spec, row in rounds[-1].items():
                label = spec if args.rounds == 1 else f"{spec} [{index + 1}/{args.rounds}]"
                print(f"{preset:<7}{label:<26}{row['ms_per_update']:>10.0f}"
                      f"{row['ms_world_model']:>9.0f}{row['ms_intrinsic']:>8.0f}"
                      f"{row['ms_intrinsic_reward']:>8.0f}{row['ms_behavior']:>9.0f}"
                      f"{megabytes(row['peak_mb']):>9}", flush=True)
        results[preset] = {spec: combine([r[spec] for r in rounds]) for spec in args.agents}
        for label, by_preset in ratios({str(i): r for i, r in enumerate(rounds)}).items():
            if by_preset:
                spread[label][preset] = sorted(by_preset.values())
    measured = ratios(results)
    for label, by_preset in measured.items():
        for preset, ratio in by_preset.items():
            values = spread[label].get(preset, [])
            rounds_note = (f" (rounds {values[0]:.2f}-{values[-1]:.2f})"
                           if len(values) > 1 else "")
            print(f"{preset:<7}{label} = {ratio:.2f}x{rounds_note}")
    out.parent.mkdir(parents=True, exist_ok=True)
    extra = {f"{label}_rounds": v for label, v in spread.items() if args.rounds > 1 and v}
    data = {"machine": where, "results": results, **measured, **extra}
    out.write_text(json.dumps(data, indent=1) + "\n")
    return data


def megabytes(value: float | None) -> str:
    """A peak for the table: whole MiB, or ``-`` when not measured."""
    return "-" if value is None else f"{value:.0f}"


def combine(rows: list[dict]) -> dict:
    """One row from the rounds of one agent: median of each time, the highest peak."""
    row = dict(rows[0])
    for key in [k for k in row if k.startswith("ms_")]:
        row[key] = statistics.median(r[key] for r in rows)
    peaks = [r["peak_mb"] for r in rows if r["peak_mb"] is not None]
    row["peak_mb"] = max(peaks) if peaks else None
    row["rounds"] = len(rows)
    return row


if __name__ == "__main__":
    main()
