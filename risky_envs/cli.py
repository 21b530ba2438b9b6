"""The ``risky-envs`` command line."""

from __future__ import annotations

import argparse
import json
import sys

import gymnasium as gym

import risky_envs


def _render(args: argparse.Namespace) -> int:
    from risky_envs._png import write_png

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


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="risky-envs", description=__doc__)
    parser.add_argument("--version", action="version", version=risky_envs.__version__)
    sub = parser.add_subparsers(dest="command", required=True)

    render = sub.add_parser("render", help="save one rgb_array frame of an env after reset")
    render.add_argument("env_id", choices=risky_envs.ENV_IDS)
    render.add_argument("--out", default="frame.png", help="PNG path (default: frame.png)")
    render.add_argument("--seed", type=int, default=0)
    render.add_argument("--kwargs", default="{}", help="env kwargs as JSON, e.g. '{\"layout\": 2}'")
    render.set_defaults(func=_render)

    from risky_envs.datasets.cli import add_parser as add_datasets_parser

    add_datasets_parser(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
