"""The whole loop on one machine: collect scripted episodes → export them → train the MLP policy
with EAIS sampling and with uniform sampling → evaluate both with `mate eval` (full horizon, and
from each stage entry point when `mate eval` has `--stage`), beside the scripted pilot (upper
bound) and the zero policy (lower bound) through the same protocol → `table.md`, `table.json`.

    PYTHONPATH=python python -m mate_train.loop --out loop [--episodes 20] [--trials 10]

Training episodes are seeds `--seed` .. `--seed + episodes - 1`; evaluation replays the partners
of held-out episodes (seeds from `--partner-seed`), so no trial's world or partner was trained
on. Every step's command and wall time go into `table.json`.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import time
import tomllib
from pathlib import Path

PYTHON_DIR = Path(__file__).resolve().parent.parent
REPO = PYTHON_DIR.parent


def log(message: str) -> None:
    print(f"[loop {time.strftime('%H:%M:%S')}] {message}", file=sys.stderr, flush=True)


class Runner:
    """Runs the loop's commands, each timed and recorded."""

    def __init__(self, mate: str, env: dict):
        self.mate = mate
        self.env = env
        self.steps: list[dict] = []

    def run(self, name: str, args: list[str], capture_json: bool = False):
        log(f"{name}: {' '.join(args)}")
        started = time.monotonic()
        out = subprocess.run(
            args,
            env=self.env,
            stdout=subprocess.PIPE if capture_json else None,
            stderr=None,
            text=True,
        )
        wall = time.monotonic() - started
        self.steps.append({"step": name, "command": args, "wall_secs": round(wall, 2)})
        if out.returncode != 0:
            raise SystemExit(f"{name} failed (exit {out.returncode}): {' '.join(args)}")
        log(f"{name}: {wall:.1f} s")
        if capture_json:
            return json.loads(out.stdout)
        return None


def eval_flags(mate: str, env: dict) -> set[str]:
    """The long flags `mate eval --help` lists."""
    text = subprocess.run(
        [mate, "eval", "--help"], env=env, capture_output=True, text=True, check=True
    ).stdout
    return {w.strip(",") for line in text.splitlines() for w in line.split() if w.startswith("--")}


def focal_stages(task: str, with_entry: bool = False) -> list[str]:
    """The focal role's stage names in the task's scene file (only those with an `entry`, the
    stage-conditioned starts, when `with_entry`)."""
    scene = tomllib.loads((REPO / "sim-scenes" / f"{task}.toml").read_text())
    for robot in scene.get("robot", []):
        if robot.get("role") == "focal":
            return [
                s["name"] for s in robot.get("stage", []) if not with_entry or "entry" in s
            ]
    return []


def row_of(name: str, sampling: str | None, start: str, report: dict) -> dict:
    return {
        "policy": name,
        "sampling": sampling,
        "start": start,
        "trials": report["trials"],
        "successes": report["successes"],
        "success_rate": report["success_rate"],
        "stages": {s["stage"]: s["rate"] for s in report["stages"]},
        "success_time_mean_secs": report.get("success_time_mean_secs"),
        "success_time_std_secs": report.get("success_time_std_secs"),
        "failures": {f["reason"]: f["count"] for f in report.get("failures", [])},
        # Stage-conditioned trials: completion of the skill they start at, and how many
        # handover worlds were byte-identical to the recording's.
        "skill_rate": (report.get("skill") or {}).get("rate"),
        "handovers_identical": report.get("handovers_identical"),
    }


def fmt(x) -> str:
    return "–" if x is None else f"{x:.2f}"


def markdown(table: dict) -> str:
    rows = table["rows"]
    stages = table["stages"]
    policies = []
    for r in rows:
        if (r["policy"], r["sampling"]) not in policies:
            policies.append((r["policy"], r["sampling"]))
    c = table["config"]
    lines = [
        f"Task `{c['task']}`, role `focal`: {c['episodes']} scripted training episodes, "
        f"{c['trials']} trials per cell, partners replayed from {c['partners']} held-out episodes; "
        f"the MLP: {c['train']['steps']} Adam steps of {c['train']['batch']} windows, "
        f"chunk {c['train']['horizon']}, hidden {c['train']['hidden']}. "
        f"Loop wall time {table['wall_secs']:.0f} s.",
        "",
        "Full horizon (success, and the share of trials that reached each stage; mean time of "
        "successful trials):",
        "",
        "| policy | sampling | trials | success | "
        + " | ".join(stages)
        + " | time of success (s) |",
        "|---|---|---|---|" + "---|" * len(stages) + "---|",
    ]
    for policy, sampling in policies:
        r = next(
            (x for x in rows if (x["policy"], x["sampling"], x["start"]) == (policy, sampling, "full")),
            None,
        )
        if r is None:
            continue
        cells = [fmt(r["stages"].get(s)) for s in stages]
        lines.append(
            f"| {policy} | {sampling or '–'} | {r['trials']} | {fmt(r['success_rate'])} | "
            + " | ".join(cells)
            + f" | {fmt(r['success_time_mean_secs'])} |"
        )
    starts = table["stage_starts"]
    lines.append("")
    if starts:
        lines += [
            "Stage-conditioned (trials handed to the policy where the stage begins: completion of "
            "that stage's skill / task success; handover worlds byte-identical to the recording):",
            "",
            "| policy | sampling | " + " | ".join(f"from {s}" for s in starts) + " | identical handovers |",
            "|---|---|" + "---|" * len(starts) + "---|",
        ]
        for policy, sampling in policies:
            cells = []
            identical = trials = 0
            for s in starts:
                r = next(
                    (x for x in rows if (x["policy"], x["sampling"], x["start"]) == (policy, sampling, s)),
                    None,
                )
                if r is None:
                    cells.append("–")
                    continue
                cells.append(f"{fmt(r['skill_rate'])} / {fmt(r['success_rate'])}")
                identical += r["handovers_identical"] or 0
                trials += r["trials"]
            lines.append(
                f"| {policy} | {sampling or '–'} | " + " | ".join(cells) + f" | {identical}/{trials} |"
            )
    else:
        lines.append(f"Stage-conditioned: not run ({table['stage_note']}).")
    lines.append("")
    return "\n".join(lines)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m mate_train.loop", description=__doc__.split("\n")[0])
    p.add_argument("--out", required=True, type=Path, help="the loop's folder (replaced)")
    p.add_argument("--mate", default=os.environ.get("MATE_BIN", "mate"), help="the mate binary")
    p.add_argument("--task", default="bottle-handoff")
    p.add_argument("--episodes", type=int, default=20, help="scripted training episodes")
    p.add_argument("--seed", type=int, default=1, help="seed of the first training episode")
    p.add_argument("--partners", type=int, default=10, help="held-out partner episodes")
    p.add_argument("--partner-seed", type=int, default=1001)
    p.add_argument("--trials", type=int, default=10, help="trials per table cell")
    p.add_argument("--ticks", type=int, default=None, help="ticks per episode and trial")
    p.add_argument("--steps", type=int, default=3000, help="Adam steps per model")
    p.add_argument("--batch", type=int, default=256)
    p.add_argument("--horizon", type=int, default=16, help="actions per predicted chunk")
    p.add_argument("--hidden", type=int, default=256)
    p.add_argument("--execution-horizon", type=int, default=8)
    p.add_argument(
        "--stages",
        default="auto",
        help="stage starts to evaluate: `auto` (the focal role's stages, when `mate eval` has "
        "--stage), `none`, or names separated by commas",
    )
    a = p.parse_args(argv)
    started = time.monotonic()
    out: Path = a.out.resolve()
    if out.exists():
        shutil.rmtree(out)
    out.mkdir(parents=True)
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(
        [str(PYTHON_DIR), *filter(None, [env.get("PYTHONPATH")])]
    )
    env.setdefault("MATE_LOG", "warn")
    r = Runner(a.mate, env)
    ticks = ["--ticks", str(a.ticks)] if a.ticks else []

    # 1. Collect.
    demo = r.run(
        "collect",
        [a.mate, "demo", "--task", a.task, "--episodes", str(a.episodes), "--seed", str(a.seed),
         "--out", str(out / "episodes"), "--json", *ticks],
        capture_json=True,
    )
    partners = r.run(
        "collect partners",
        [a.mate, "demo", "--task", a.task, "--episodes", str(a.partners), "--seed",
         str(a.partner_seed), "--out", str(out / "partners"), "--json", *ticks],
        capture_json=True,
    )

    # 2. Export (state only: no camera is rendered).
    dataset = out / "dataset"
    export = r.run(
        "export",
        [a.mate, "export", str(out / "episodes"), "--out", str(dataset), "--eyes", "none", "--json"],
        capture_json=True,
    )

    # 3. Train, EAIS and uniform, the same steps on the same batch size.
    train = {}
    for sampling in ("eais", "uniform"):
        train[sampling] = r.run(
            f"train {sampling}",
            [sys.executable, "-m", "mate_train.train", str(dataset), "--sampling", sampling,
             "--out", str(out / f"model-{sampling}.npz"), "--steps", str(a.steps),
             "--batch", str(a.batch), "--horizon", str(a.horizon), "--hidden", str(a.hidden)],
            capture_json=True,
        )

    # 4. Evaluate.
    flags = eval_flags(a.mate, env)
    if a.stages == "none":
        starts, note = [], "not asked for"
    elif "--stage" not in flags:
        starts, note = [], "`mate eval` has no --stage option"
    elif a.stages == "auto":
        starts, note = focal_stages(a.task, with_entry=True), ""
    else:
        starts, note = [s for s in a.stages.split(",") if s], ""
    policies = [
        ("scripted", None, "scripted"),
        ("zero", None, "zero"),
    ]
    # The venv's `mate-policy` script (python/mate_client), else the same runner as a module.
    script = Path(sys.executable).with_name("mate-policy")
    runner = str(script) if script.is_file() else f"{sys.executable} -m mate_client.runner"
    for sampling in ("eais", "uniform"):
        model = out / f"model-{sampling}.npz"
        policies.append(
            (
                "mlp",
                sampling,
                f"cmd:{runner} mate_train.policy:MlpPolicy "
                f"{model} {{endpoint}} {{session}} --robot {{robot}} --session {{session}} "
                f"--connect {{endpoint}}",
            )
        )
    rows = []
    for start in [None, *starts]:
        for name, sampling, policy in policies:
            tag = f"{name}-{sampling}" if sampling else name
            folder = out / "eval" / (start or "full") / tag
            args = [a.mate, "eval", "--task", a.task, "--policy", policy, "--trials",
                    str(a.trials), "--seed", str(a.partner_seed), "--partners",
                    str(out / "partners"), "--no-image", "--execution-horizon",
                    str(a.execution_horizon), "--out", str(folder), "--json", *ticks]
            if start:
                args += ["--stage", start]
            report = r.run(f"eval {tag} {start or 'full'}", args, capture_json=True)
            rows.append(row_of(name, sampling, start or "full", report))

    table = {
        "config": {
            "task": a.task,
            "episodes": a.episodes,
            "seed": a.seed,
            "partners": a.partners,
            "partner_seed": a.partner_seed,
            "trials": a.trials,
            "ticks": a.ticks,
            "execution_horizon": a.execution_horizon,
            "train": {"steps": a.steps, "batch": a.batch, "horizon": a.horizon,
                      "hidden": [a.hidden, a.hidden]},
            "policy": "numpy MLP behaviour cloning (mate_train), not PyTorch ACT",
        },
        "collect": {
            "successes": sum(1 for e in demo if e.get("outcome") == "EPISODE_OUTCOME_SUCCESS"),
            "episodes": len(demo),
            "partner_successes": sum(
                1 for e in partners if e.get("outcome") == "EPISODE_OUTCOME_SUCCESS"
            ),
        },
        "export": export,
        "train": train,
        "stages": focal_stages(a.task),
        "stage_starts": starts,
        "stage_note": note,
        "rows": rows,
        "steps": r.steps,
        "wall_secs": round(time.monotonic() - started, 1),
    }
    (out / "table.json").write_text(json.dumps(table, indent=2) + "\n")
    (out / "table.md").write_text(markdown(table))
    print(markdown(table))
    return 0


if __name__ == "__main__":
    sys.exit(main())
