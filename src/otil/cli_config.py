"""``--config FILE`` of ``otil train`` and ``otil rl``: settings from a file, merged under the flags.

A file is JSON, YAML (``.yaml`` / ``.yml``) or TOML (``.toml``), in one of two forms:

- **flags**: the command's flags by name, hyphens or underscores, e.g. (YAML)::

      env: dmc:cartpole_swingup
      demos: data/demos/cartpole_swingup.npz
      hidden-dim: 256
      cost: euclidean
      agent: {tau: 0.005}          # --agent KEY=VALUE pairs (a list of "KEY=VALUE" works too)

- **a run's own config.json** (``{"command": "train", "args": {...}}``): the arguments it was started
  with, so ``otil train --config runs/x/config.json --out runs/y --seed 1`` runs it again with
  another seed (and without ``--seed``, exactly again: the same frame sequence and returns).

- **a shipped preset by name** (`SHIPPED`: ``--config pixels-cpu``), a flags file that comes with otil.

A flag given on the command line wins over the file; the file wins over the defaults. ``--agent`` and
``--dac`` pairs merge with the file's, key by key (the command line's value wins for a key in both).
"""

from __future__ import annotations

import argparse
import contextlib
import copy
import json
import os
from typing import Any

from otil.suggest import boolean

#: run arguments (a config.json's ``args``) -> the flag that sets each, per command; None: handled apart
_RUN_ARGS = {
    "train": {"env_id": "env", "demos": "demos", "method": "method", "obs": "obs", "frames": "frames", "seed": "seed",
              "eval_every": "eval_every", "eval_episodes": "eval_episodes", "device": "device",
              "checkpoint_every": "checkpoint_every", "video": "video", "action_repeat": "action_repeat",
              "backbone": "backbone", "init_from": "init_from", "compile_mode": "compile", "agent_overrides": None,
              "reward_overrides": None, "env_kwargs": None, "wandb": None},
    "rl": {"env_id": "env", "obs": "obs", "frames": "frames", "seed": "seed", "hidden_dim": "hidden_dim",
           "seed_frames": "seed_frames", "eval_every": "eval_every", "eval_episodes": "eval_episodes",
           "device": "device", "checkpoint_every": "checkpoint_every", "backbone": "backbone",
           "compile_mode": "compile", "agent_overrides": None, "env_kwargs": None, "wandb": None},
}


#: the shipped presets ``--config NAME`` takes (files in otil/shipped/configs)
SHIPPED_DIR = os.path.join(os.path.dirname(os.path.abspath(__file__)), "shipped", "configs")
SHIPPED = tuple(sorted(f[:-5] for f in os.listdir(SHIPPED_DIR) if f.endswith(".toml")))


def load_file(path: str) -> dict[str, Any]:
    """The mapping in a JSON, YAML or TOML file (by its extension; anything else is read as JSON), or in the
    shipped preset of that name (`SHIPPED`) when no such file exists."""
    if not os.path.isfile(path) and path in SHIPPED:
        path = os.path.join(SHIPPED_DIR, path + ".toml")
    if not os.path.isfile(path):
        raise FileNotFoundError(f"--config {path}: no such file (shipped presets: {', '.join(SHIPPED)})")
    ext = os.path.splitext(path)[1].lower()
    try:
        if ext in (".yaml", ".yml"):
            import yaml

            with open(path) as f:
                data = yaml.safe_load(f)  # plain data only: no tags that build objects
        elif ext == ".toml":
            try:
                import tomllib
            except ModuleNotFoundError:  # Python 3.10
                import tomli as tomllib  # type: ignore[no-redef]
            with open(path, "rb") as f:
                data = tomllib.load(f)
        else:
            with open(path) as f:
                data = json.load(f)
    except (ValueError, TypeError) as exc:  # json, tomllib and yaml errors are ValueErrors or YAMLErrors
        raise ValueError(f"--config {path} is not valid {ext.lstrip('.') or 'JSON'}: {exc}") from None
    except Exception as exc:  # yaml.YAMLError
        if type(exc).__module__.startswith("yaml"):
            raise ValueError(f"--config {path} is not valid YAML: {exc}") from None
        raise
    if not isinstance(data, dict):
        raise ValueError(f"--config {path} must hold a mapping of settings, not {type(data).__name__}")
    return data


def _pairs(value: Any, key: str) -> list[str]:
    """``{"tau": 0.005}`` or ``["tau=0.005"]`` -> ``["tau=0.005"]`` (what --agent and --dac take)."""
    if isinstance(value, dict):
        return [f"{k}={json.dumps(v) if isinstance(v, (bool, type(None))) else v}" for k, v in value.items()]
    if isinstance(value, list) and all(isinstance(v, str) and "=" in v for v in value):
        return list(value)
    raise ValueError(f"--config: {key} takes a mapping (KEY: VALUE) or a list of 'KEY=VALUE', got {value!r}")


def run_config_flags(cfg: dict[str, Any], command: str, reward_flags: dict[str, tuple]) -> dict[str, Any]:
    """A run's config.json -> the flag values that start the same run."""
    if cfg.get("command") != command:
        raise ValueError(f"--config: that config.json is of 'otil {cfg.get('command')}', not 'otil {command}'")
    args, known = cfg["args"], _RUN_ARGS[command]
    unknown = sorted(set(args) - set(known))
    if unknown:
        raise ValueError(f"--config: config.json has arguments this otil does not know: {', '.join(unknown)}")
    flags = {dest: args[k] for k, dest in known.items() if dest is not None and k in args}
    env_kwargs = dict(args.get("env_kwargs") or {})
    repeat = env_kwargs.pop("action_repeat", None)
    if command == "rl" and repeat is not None:
        flags["action_repeat"] = repeat
    if "size" in env_kwargs:
        flags["frame_size"] = env_kwargs.pop("size")
    if env_kwargs:
        raise ValueError(f"--config: environment options {sorted(env_kwargs)} have no flag; run it from Python "
                         "(otil.train.imitate / otil.train.rl with env_kwargs=...)")
    if args.get("wandb"):
        flags["wandb"] = True
        flags.update({f"wandb_{k}": v for k, v in args["wandb"].items() if k in ("project", "group", "name")})
    agent = dict(args.get("agent_overrides") or {})
    if agent:
        flags["agent"] = _pairs(agent, "agent_overrides")
    reward = dict(args.get("reward_overrides") or {})
    if reward and args.get("method") == "dac":
        flags["dac"] = _pairs(reward, "reward_overrides")
    elif reward:
        by_name = {name: flag.replace("-", "_") for flag, (name, _, _) in reward_flags.items()}
        missing = sorted(set(reward) - set(by_name))
        if missing:
            raise ValueError(f"--config: reward overrides {', '.join(missing)} have no flag")
        flags.update({by_name[k]: v for k, v in reward.items()})
    return flags


def given_dests(subparser: argparse.ArgumentParser, argv: list[str]) -> set[str]:
    """The destinations of the flags ``argv`` (the command's own arguments) names explicitly."""
    probe = copy.deepcopy(subparser)
    probe._defaults = {}
    for action in probe._actions:
        action.default = argparse.SUPPRESS
        action.required = False
    return set(vars(probe.parse_args(argv)))


def _typed(path: str, dest: str, action: argparse.Action, value: Any) -> Any:
    """``value`` checked against its flag's type: a boolean flag takes true or false (the string "false" is
    not false), a number flag a number of its kind, any other flag a string. One clear error each."""
    flag = "--" + dest.replace("_", "-")
    kind = type(value).__name__
    if isinstance(action, (argparse._StoreTrueAction, argparse._StoreFalseAction)):
        if not isinstance(value, bool):
            raise ValueError(f"--config {path}: {dest} ({flag}) is a switch and takes true or false, got {value!r} "
                             f"(a {kind})")
        return value
    if value is None:
        return None
    if action.type is boolean:  # a flag that takes a value of true or false (--warm-start false)
        if isinstance(value, (bool, str)):
            with contextlib.suppress(ValueError):
                return boolean(value)
        raise ValueError(f"--config {path}: {dest} ({flag}) takes true or false, got {value!r} (a {kind})")
    if action.type in (int, float):  # a number of the flag's kind, or a string that parses as one
        accepted = (int,) if action.type is int else (int, float)
        if isinstance(value, str):
            with contextlib.suppress(ValueError):
                return action.type(value)
        elif isinstance(value, accepted) and not isinstance(value, bool):
            return action.type(value)
        what = "an integer" if action.type is int else "a number"
        raise ValueError(f"--config {path}: {dest} ({flag}) takes {what}, got {value!r} (a {kind})")
    if not isinstance(value, str):
        raise ValueError(f"--config {path}: {dest} ({flag}) takes a string (as on the command line, e.g. "
                         f"{dest}: \"{value}\"), got {value!r} (a {kind})")
    return value if action.type in (None, str) else action.type(value)


def apply_config(args: argparse.Namespace, argv: list[str], *, reward_flags: dict[str, tuple]) -> None:
    """Fill ``args`` with the settings of ``args.config`` that no flag in ``argv`` gave (see the module doc)."""
    parser: argparse.ArgumentParser = args.subparser
    if args.resume:
        raise ValueError("--config starts a run; --resume continues one with its own config.json: give one of them")
    data = load_file(args.config)
    if "command" in data and "args" in data:
        settings = run_config_flags(data, args.command, reward_flags)
    else:
        settings = {k.replace("-", "_"): v for k, v in data.items()}
    actions = {a.dest: a for a in parser._actions if a.option_strings}
    unknown = sorted(set(settings) - set(actions) - {"help", "config", "resume"})
    if unknown or {"config", "resume"} & set(settings):
        bad = unknown or sorted({"config", "resume"} & set(settings))
        valid = ", ".join(sorted(d for d in actions if d not in ("help", "config", "resume")))
        raise ValueError(f"--config {args.config}: unknown setting(s) {', '.join(bad)} for otil {args.command}; "
                         f"valid: {valid}")
    given = given_dests(parser, argv)
    for dest, value in settings.items():
        action = actions[dest]
        if dest in ("agent", "dac") and value is not None:
            # KEY=VALUE lists merge: the file's pairs first, the command line's after them (a key given on
            # both takes the command line's value, since the later pair wins)
            value = _pairs(value, dest) + (list(getattr(args, dest) or []) if dest in given else [])
        elif dest in given:
            continue
        else:
            value = _typed(args.config, dest, action, value)
        if action.choices is not None and value is not None and value not in action.choices:
            raise ValueError(f"--config {args.config}: {dest} must be one of {', '.join(map(str, action.choices))}, "
                             f"got {value!r}")
        setattr(args, dest, value)
