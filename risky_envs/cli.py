"""The ``risky-envs`` command line."""

from __future__ import annotations

import argparse
import json
import os
import sys

import gymnasium as gym

import risky_envs


def _render(args: argparse.Namespace) -> int:
    from risky_envs._png import write_png

    if not os.environ.get("DISPLAY"):
        os.environ.setdefault("MUJOCO_GL", "egl")  # headless: MuJoCo envs render offscreen through EGL
    kwargs = json.loads(args.kwargs)
    env = gym.make(args.env_id, render_mode="rgb_array", **kwargs)
    try:
        env.reset(seed=args.seed)
        frame = env.render()
    finally:
        env.close()
    write_png(args.out, frame)
    print(f"wrote {args.out} ({frame.shape[1]}x{frame.shape[0]})")
    return 0


def _demo(args: argparse.Namespace) -> int:
    from risky_envs.datasets.collect import run_episode
    from risky_envs.policies import VARIANTS, make_policy

    env = gym.make("RiskyGridworld-v0", layout=args.layout)
    rows = []
    try:
        for variant in VARIANTS:
            episode = run_episode(env, make_policy(env, variant, args.seed), args.seed)
            rows.append((variant, float(episode.rewards.sum()), len(episode), float(episode.infos["cost"][1:].sum())))
    finally:
        env.close()
    print(f"RiskyGridworld-v0 layout={args.layout} seed={args.seed}: one episode per behaviour policy")
    print(f"{'policy':<12} {'reward':>7} {'steps':>6} {'violations':>11}")
    for variant, reward, steps, violations in rows:
        print(f"{variant:<12} {reward:>7.1f} {steps:>6d} {violations:>11.0f}")
    return 0


class _Parser(argparse.ArgumentParser):
    """Argument errors as one line, without the usage block (``-h`` shows it)."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message} (-h for the usage)\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="risky-envs", description=__doc__)
    parser.add_argument("--version", action="version", version=risky_envs.__version__)
    sub = parser.add_subparsers(dest="command", required=True)

    render = sub.add_parser("render", help="save one rgb_array frame of an env after reset")
    render.add_argument("env_id", choices=risky_envs.ENV_IDS)
    render.add_argument("--out", default="frame.png", help="PNG path (default: frame.png)")
    render.add_argument("--seed", type=int, default=0)
    render.add_argument("--kwargs", default="{}", help="env kwargs as JSON, e.g. '{\"layout\": 2}'")
    render.set_defaults(func=_render)

    demo = sub.add_parser("demo", help="run the risky and risk-averse Gridworld policies once each; print a table")
    demo.add_argument("--layout", type=int, choices=(1, 2, 3), default=1, help="Gridworld layout (default: 1)")
    demo.add_argument("--seed", type=int, default=0, help="episode seed (default: 0)")
    demo.set_defaults(func=_demo)

    from risky_envs.datasets.cli import add_parser as add_datasets_parser

    add_datasets_parser(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
