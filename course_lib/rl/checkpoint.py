"""Save and load a trained policy: weights, observation statistics and config in one file."""

from __future__ import annotations

from pathlib import Path

import torch

from course_lib.rl.config import TrainConfig
from course_lib.rl.policies import ActorCritic

FORMAT = "course_lib.rl.policy/1"


def save_policy(path, policy: ActorCritic, config: TrainConfig | None = None) -> Path:
    """Write ``policy`` (its state dict holds the normalizer's statistics) and ``config``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    payload = {
        "format": FORMAT,
        "spec": policy.spec,
        "state_dict": policy.state_dict(),
        "config": None if config is None else config.to_dict(),
    }
    torch.save(payload, path)
    return path


def load_policy(path) -> tuple[ActorCritic, TrainConfig | None]:
    """Read a file written by :func:`save_policy`: ``(policy, config)``."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no saved policy at {path}")
    payload = torch.load(path, weights_only=True)
    if not isinstance(payload, dict) or payload.get("format") != FORMAT:
        raise ValueError(f"{path} is not a policy saved by course_lib.rl.save_policy")
    spec = payload["spec"]
    policy = ActorCritic(
        spec["obs_dim"],
        spec["action"],
        hidden=tuple(spec["hidden"]),
        log_std_init=spec["log_std_init"],
        normalize_obs=spec["normalize_obs"],
    )
    policy.load_state_dict(payload["state_dict"])
    config = payload["config"]
    if config is not None:
        config["hidden"] = tuple(config["hidden"])
        config = TrainConfig.from_dict(config)
    return policy, config
