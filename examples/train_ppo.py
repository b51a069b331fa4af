"""Train PPO (stable-baselines3) on one of relaysim's registered environments, save it with a
card of how it was made, and compare it with the built-in strategies on paired seeds
(docs/rl.md).

    pip install -e '.[rl]'
    pip install torch==2.13.0 stable-baselines3    # or torch's CPU build (docs/rl.md)
    python examples/train_ppo.py --out ppo-run                     # paper-s2, 300,000 steps

The settings that learn (docs/rl.md, "Settings that learn"): 10-second steps
(``decision_every_periods`` 1000, the suite's default), a discount of 0.999 (about 1,000 steps,
three hours of flight, ahead), episodes of 2,000,000 periods and rewards normalised by
stable-baselines3's ``VecNormalize`` (observations are left as they are: they are already
scaled, and a policy run as a strategy sees them raw). One environment per core, in
subprocesses. Training episodes start from seeds 1000 and up, so the evaluation seeds of
``relaysim compare`` (the scenario's, 1 and up) are never trained on.
"""

from __future__ import annotations

import argparse
import functools
import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path


def make_env(env_id: str):
    """One environment; in a subprocess too, where relaysim.gym must be imported to register it."""
    import gymnasium as gym

    import relaysim.gym  # noqa: F401 - registers the environments

    return gym.make(env_id)


def main(argv: list[str] | None = None) -> int:
    raw = argparse.RawDescriptionHelpFormatter
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=raw)
    parser.add_argument("--env", default="relaysim/PaperS2-v0", help="a suite environment (relaysim envs)")
    parser.add_argument("--timesteps", type=int, default=300_000, help="environment steps to train for")
    parser.add_argument("--envs", type=int, default=2, help="parallel environments (one per core)")
    parser.add_argument("--seed", type=int, default=0, help="PPO's seed (the environments start from 1000)")
    parser.add_argument("--gamma", type=float, default=0.999, help="discount factor")
    parser.add_argument("--out", default="ppo-run", help="folder for the model, its card, the comparison")
    parser.add_argument("--replications", type=int, default=0, help="paired seeds to compare on (0: none)")
    parser.add_argument(
        "--compare-periods", type=int, default=None, help="periods a compared run (default: all)"
    )
    parser.add_argument(
        "--progress", action="store_true", help="stable-baselines3's progress bar (tqdm, rich)"
    )
    args = parser.parse_args(argv)

    import gymnasium as gym
    import stable_baselines3
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecNormalize

    import relaysim
    import relaysim.gym  # noqa: F401 - registers the environments

    torch.set_num_threads(1)  # the environments take the other cores
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    spec = gym.spec(args.env)
    vec = SubprocVecEnv if args.envs > 1 else DummyVecEnv
    envs = make_vec_env(functools.partial(make_env, args.env), n_envs=args.envs, seed=1000, vec_env_cls=vec)
    envs = VecNormalize(envs, norm_obs=False, norm_reward=True, gamma=args.gamma)
    model = PPO("MlpPolicy", envs, gamma=args.gamma, seed=args.seed, device="cpu", verbose=0)
    started = time.perf_counter()
    model.learn(total_timesteps=args.timesteps, progress_bar=args.progress)
    wall = time.perf_counter() - started
    envs.close()
    path = out / "ppo_relay.zip"
    model.save(path)
    card = {
        "env": args.env,
        "scenario": spec.kwargs["scenario"],
        "decision_every_periods": spec.kwargs["decision_every_periods"],
        "episode_periods": spec.kwargs["overrides"]["duration.control_periods"],
        "algorithm": "PPO (MlpPolicy, stable-baselines3 defaults otherwise)",
        "gamma": args.gamma,
        "reward_normalisation": "VecNormalize(norm_obs=False, norm_reward=True)",
        "timesteps": args.timesteps,
        "envs": args.envs,
        "seed": args.seed,
        "env_seeds_from": 1000,
        "wall_s": round(wall, 1),
        "cores": os.cpu_count(),
        "command": "python examples/train_ppo.py " + " ".join(argv if argv is not None else sys.argv[1:]),
        "versions": {
            "relaysim": relaysim.__version__,
            "stable_baselines3": stable_baselines3.__version__,
            "torch": torch.__version__,
            "python": platform.python_version(),
        },
    }
    (out / "ppo_relay.json").write_text(json.dumps(card, indent=2) + "\n")
    print(f"saved {path} ({path.stat().st_size / 1024:.0f} KiB) after {wall:.0f} s of training")
    if args.replications <= 0:
        return 0

    # The trained policy beside the built-in strategies, through the ordinary compare (paired seeds).
    cmd = [
        sys.executable, "-m", "relaysim", "compare", card["scenario"],
        "--strategies", "capf,fixed,policy", "--baseline", "capf", "--policy-model", str(path),
        "-r", str(args.replications), "--out", str(out / "results"),
        "--set", f"strategy_params.policy.decision_every_periods={card['decision_every_periods']}",
    ]  # fmt: skip
    if args.compare_periods is not None:
        cmd += ["--set", f"duration.control_periods={args.compare_periods}"]
    return subprocess.run(cmd, check=False).returncode


if __name__ == "__main__":
    raise SystemExit(main())
