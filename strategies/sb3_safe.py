"""sb3_safe: a stable-baselines3 model file read as data, without unpickling anything.

stable-baselines3's own ``PPO.load`` unpickles (cloudpickle) parts of a model's zip, and an
unpickled file can run any code. This module reads the same zip as data (docs/security.md):

* ``data`` is parsed as JSON only. The policy's class is read from the opcodes of its pickled
  reference (:mod:`pickletools`, which parses a pickle without running it), the spaces and
  ``policy_kwargs`` from the readable fields stable-baselines3 writes beside each pickled value
  (the activation function by name, from :data:`ACTIVATIONS`).
* ``policy.pth`` (a torch ``state_dict``) is checked, before torch is imported, to name no
  global outside the tensor-rebuild allow-list :data:`TENSOR_GLOBALS`, then loaded with
  ``torch.load(..., weights_only=True)`` (torch's restricted unpickler: tensors only).
* The layers are read from the weights' names and shapes, checked against the one
  architecture each supported policy class builds with its MLP policy (PPO and A2C:
  ``ActorCriticPolicy``; SAC: ``SACPolicy``; TD3 and DDPG: ``TD3Policy``; a flat float
  observation), and rebuilt from the same torch modules, so the action is the one
  ``model.predict(obs, deterministic=True)`` returns: the policy net's mean action, clipped to
  the action space (PPO, A2C), or squashed by tanh and rescaled to it (SAC, TD3, DDPG).

Anything else (another policy class, a custom feature extractor, an activation outside the
allow-list, a pickle naming any other global) raises :class:`NeedsUnpickling`, whose message
names ``--trust-policy-model``. Assumed: the file was written by stable-baselines3 2.x; the
readable fields say what its pickled values hold (a file whose fields lie gets the action its
fields and weights describe, and still runs no code). Only ``pytorch_variables.pth`` and the
optimizers' files, which a deterministic action does not use, are not read.
"""

from __future__ import annotations

import base64
import binascii
import io
import json
import os
import pickletools
import re
import stat
import zipfile
from collections.abc import Callable
from typing import Any, NamedTuple

import numpy as np

#: The most read of a model file, and of its ``data`` member.
MAX_MODEL_BYTES = 256 * 2**20
MAX_DATA_BYTES = 16 * 2**20

TRUST = (
    "pass --trust-policy-model to load it with stable-baselines3, which unpickles it and so can run any code"
)

#: The globals a torch state_dict's pickle may name (a subset of what torch's weights_only
#: unpickler allows): the dict, the tensor rebuild function and the float storages.
TENSOR_GLOBALS = frozenset(
    {
        ("collections", "OrderedDict"),
        ("torch._utils", "_rebuild_tensor_v2"),
        ("torch", "FloatStorage"),
        ("torch", "DoubleStorage"),
        ("torch", "HalfStorage"),
        ("torch", "BFloat16Storage"),
    }
)

#: The policy classes read (what ``MlpPolicy`` is for each algorithm) and their family.
POLICY_CLASSES = {
    ("stable_baselines3.common.policies", "ActorCriticPolicy"): "actor-critic",  # PPO, A2C
    ("stable_baselines3.sac.policies", "SACPolicy"): "sac",
    ("stable_baselines3.td3.policies", "TD3Policy"): "td3",  # TD3, DDPG
}
#: stable-baselines3's default activation of each family.
DEFAULT_ACTIVATION = {"actor-critic": "Tanh", "sac": "ReLU", "td3": "ReLU"}
#: Activation functions read, by their class name in torch.nn (built without arguments, as
#: stable-baselines3 builds them).
ACTIVATIONS = ("Tanh", "ReLU", "LeakyReLU", "ELU", "SiLU", "GELU", "Sigmoid")

#: policy_kwargs that do not change the deterministic action (the layer sizes are read from
#: the weights; the observation is a flat float vector, never an image).
KWARGS_IGNORED = frozenset(
    {
        "net_arch", "ortho_init", "log_std_init", "full_std", "use_expln", "optimizer_class",
        "optimizer_kwargs", "normalize_images", "share_features_extractor", "n_critics", "use_sde",
    }
)  # fmt: skip
#: policy_kwargs read: the activation, squashing (actor-critic with gSDE), SAC's clip of the
#: mean (with gSDE), and the feature extractor (which must be the default, a flatten).
KWARGS_READ = frozenset({"activation_fn", "squash_output", "clip_mean", "features_extractor_class",
                         "features_extractor_kwargs"})  # fmt: skip
BOX_TYPES = ("<class 'gymnasium.spaces.box.Box'>", "<class 'gym.spaces.box.Box'>")
FLATTEN = "<class 'stable_baselines3.common.torch_layers.FlattenExtractor'>"


class NeedsUnpickling(ValueError):
    """A model file the safe reader cannot read without unpickling (message names the flag)."""


def refuse(where: str, why: str) -> NeedsUnpickling:
    return NeedsUnpickling(f"{where}: {why}; {TRUST}")


class Model(NamedTuple):
    """A loaded policy: its deterministic action and the sizes it was trained on."""

    act: Callable[[np.ndarray], np.ndarray]
    observation_size: int
    action_size: int


# --------------------------------------------------------------------------- the file


def read_model_file(path: str) -> bytes:
    """The bytes of a regular file of at most MAX_MODEL_BYTES; ValueError saying what it is
    otherwise (a folder, a FIFO or a device is refused before it is read)."""
    where = f"--policy-model {path}"
    try:
        info = os.stat(path)
    except FileNotFoundError:
        raise ValueError(f"{where}: no such file") from None
    except OSError as exc:
        raise ValueError(f"{where}: cannot read ({exc.strerror})") from None
    if stat.S_ISDIR(info.st_mode):
        raise ValueError(f"{where}: is a folder; give the model's .zip file")
    if not stat.S_ISREG(info.st_mode):
        raise ValueError(
            f"{where}: not a regular file (a FIFO, a device or a socket); give the model's .zip file"
        )
    try:
        # O_NONBLOCK: should it have become a FIFO since, opening it does not wait for a writer.
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
        with os.fdopen(fd, "rb") as f:
            if not stat.S_ISREG(os.fstat(f.fileno()).st_mode):
                raise ValueError(f"{where}: not a regular file; give the model's .zip file")
            data = f.read(MAX_MODEL_BYTES + 1)
    except OSError as exc:
        raise ValueError(f"{where}: cannot read ({exc.strerror})") from None
    if len(data) > MAX_MODEL_BYTES:
        raise ValueError(f"{where}: more than {MAX_MODEL_BYTES // 2**20} MB is too large for a policy model")
    return data


def _member(archive: zipfile.ZipFile, name: str, limit: int, where: str) -> bytes:
    try:
        info = archive.getinfo(name)
    except KeyError:
        raise ValueError(f"{where}: not a stable-baselines3 model (no '{name}' in the zip)") from None
    if info.file_size > limit:
        raise ValueError(f"{where}: its '{name}' is larger than {limit // 2**20} MB")
    try:
        with archive.open(info) as f:
            data = f.read(limit + 1)
    except (OSError, zipfile.BadZipFile, EOFError, RuntimeError, NotImplementedError) as exc:
        raise ValueError(f"{where}: its '{name}' cannot be read ({exc})") from None
    if len(data) > limit:
        raise ValueError(f"{where}: its '{name}' is larger than {limit // 2**20} MB")
    return data


# --------------------------------------------------------------------------- pickles, unrun

_STRING_PUSH = {"SHORT_BINUNICODE", "BINUNICODE", "BINUNICODE8", "UNICODE"}
_MEMO_PUT = {"PUT", "BINPUT", "LONG_BINPUT"}
_MEMO_GET = {"GET", "BINGET", "LONG_BINGET"}
_NO_STACK = {"PROTO", "FRAME"}


def pickle_globals(data: bytes) -> list[tuple[str, str]] | None:
    """The globals a pickle names, in order, read from its opcodes without running it; None if
    it names one that the opcodes do not spell out (an extension code, or a STACK_GLOBAL whose
    two names are not string literals pushed just before it). ValueError if it is no pickle."""
    names: list[tuple[str, str]] = []
    top: list[Any] = [None, None]  # the top two stack values when known strings, else None
    memo: dict[int, Any] = {}
    try:
        for op, arg, _ in pickletools.genops(data):
            name = op.name
            if name in _STRING_PUSH:
                top = [top[1], arg]
            elif name in _MEMO_GET:
                top = [top[1], memo.get(arg)]
            elif name == "MEMOIZE":
                memo[len(memo)] = top[1]
            elif name in _MEMO_PUT:
                memo[arg] = top[1]
            elif name in _NO_STACK:
                pass
            elif name in ("GLOBAL", "INST"):
                module, _, attr = str(arg).partition(" ")
                names.append((module, attr))
                top = [None, None]
            elif name == "STACK_GLOBAL":
                if not (isinstance(top[0], str) and isinstance(top[1], str)):
                    return None
                names.append((top[0], top[1]))
                top = [None, None]
            elif name.startswith("EXT"):
                return None
            else:
                top = [None, None]
    except Exception as exc:  # noqa: BLE001 - genops raises ValueError and others on bad bytes
        raise ValueError(f"not a pickle ({type(exc).__name__}: {exc})") from None
    return names


def pickled_reference(blob: bytes) -> tuple[str, str] | None:
    """(module, name) if ``blob`` is a pickle of nothing but a reference to one global (how a
    class importable by name is pickled), else None."""
    plain = _STRING_PUSH | _MEMO_PUT | _NO_STACK | {"MEMOIZE", "GLOBAL", "STACK_GLOBAL", "STOP"}
    try:
        ops = [op.name for op, _, _ in pickletools.genops(blob)]
        names = pickle_globals(blob)
    except Exception:  # noqa: BLE001 - not a pickle: not a reference either
        return None
    if names is None or len(names) != 1 or not set(ops) <= plain:
        return None
    return names[0]


def _check_state_dict_pickle(pth: bytes, where: str) -> None:
    """NeedsUnpickling unless ``policy.pth`` is a torch zip whose pickle names only tensors."""
    try:
        inner = zipfile.ZipFile(io.BytesIO(pth))
        pickles = [n for n in inner.namelist() if n.count("/") == 1 and n.endswith("/data.pkl")]
    except (zipfile.BadZipFile, OSError, ValueError, EOFError):
        raise refuse(where, "its policy.pth is not in torch's zip format") from None
    if len(pickles) != 1:
        raise refuse(where, "its policy.pth holds no single data.pkl")
    data_pkl = _member(inner, pickles[0], MAX_MODEL_BYTES, where)
    try:
        names = pickle_globals(data_pkl)
    except ValueError as exc:
        raise refuse(where, f"its policy.pth is {exc}") from None
    if names is None:
        raise refuse(where, "its policy.pth names objects only unpickling can resolve")
    other = sorted({f"{m}.{a}" for m, a in names if (m, a) not in TENSOR_GLOBALS})
    if other:
        raise refuse(where, f"its policy.pth holds more than tensors (it names {', '.join(other)[:200]})")


# --------------------------------------------------------------------------- data (JSON)


class _Spec(NamedTuple):
    family: str
    activation: str
    squash: bool  # the mean is squashed by tanh and rescaled (else clipped) to the space
    clip_mean: float
    observation_size: int
    low: np.ndarray  # the action space's bounds (float32)
    high: np.ndarray


def _box(space: Any, what: str, where: str) -> int:
    if not isinstance(space, dict) or space.get(":type:") not in BOX_TYPES:
        kind = space.get(":type:") if isinstance(space, dict) else type(space).__name__
        raise refuse(where, f"its {what} space is {str(kind)[:80]}, not a Box")
    shape = space.get("_shape")
    if not (isinstance(shape, list) and len(shape) == 1 and type(shape[0]) is int and 0 < shape[0] < 10**6):
        raise refuse(where, f"its {what} space is not a flat vector (shape {shape!r:.40})")
    if space.get("dtype") != "float32":
        raise refuse(where, f"its {what} space is {space.get('dtype')!r:.40}, not float32")
    return shape[0]


def _bounds(space: dict, key: str, size: int, where: str) -> np.ndarray:
    text = space.get(key)
    try:
        if not isinstance(text, str) or "..." in text:
            raise ValueError
        values = np.array([float(x) for x in text.strip().strip("[]").split()], dtype=np.float32)
        if values.shape != (size,):
            raise ValueError
    except ValueError:
        raise refuse(where, f"its action space's {key} cannot be read ({text!r:.60})") from None
    return values


def _activation(value: Any, where: str) -> str:
    match = re.fullmatch(r"<class 'torch\.nn\.modules\.activation\.(\w+)'>", str(value))
    if match is None or match.group(1) not in ACTIVATIONS:
        raise refuse(
            where, f"its activation function {str(value)[:80]} is not one of {', '.join(ACTIVATIONS)}"
        )
    return match.group(1)


def read_spec(data: dict, where: str) -> _Spec:
    """What a deterministic action needs from a model's ``data`` JSON, or NeedsUnpickling."""
    blob = data.get("policy_class")
    ref = None
    if isinstance(blob, dict) and isinstance(blob.get(":serialized:"), str):
        try:
            ref = pickled_reference(base64.b64decode(blob[":serialized:"], validate=True))
        except (binascii.Error, ValueError):
            ref = None
    if ref is None:
        raise refuse(where, "its policy class is not a plain reference to a class")
    family = POLICY_CLASSES.get(ref)
    if family is None:
        raise refuse(
            where,
            f"its policy class {ref[0]}.{ref[1]} is not one read without unpickling "
            f"(MlpPolicy of PPO, A2C, SAC, TD3 or DDPG)",
        )
    kwargs = data.get("policy_kwargs", {})
    if not isinstance(kwargs, dict):
        raise refuse(where, "its policy_kwargs are not a mapping")
    kwargs = {k: v for k, v in kwargs.items() if k not in (":type:", ":serialized:")}
    unknown = sorted(set(kwargs) - KWARGS_IGNORED - KWARGS_READ)
    if unknown:
        raise refuse(where, f"its policy_kwargs {', '.join(unknown)[:120]} are not read without unpickling")
    extractor = kwargs.get("features_extractor_class", FLATTEN)
    if extractor != FLATTEN or kwargs.get("features_extractor_kwargs", {}) not in ({}, None):
        raise refuse(where, f"its feature extractor {str(extractor)[:80]} is not the default")
    activation = (
        _activation(kwargs["activation_fn"], where)
        if "activation_fn" in kwargs
        else DEFAULT_ACTIVATION[family]
    )
    squash = family != "actor-critic" or kwargs.get("squash_output", False) is True
    if family == "actor-critic" and squash and data.get("use_sde") is not True:
        raise ValueError(f"{where}: squash_output without use_sde (stable-baselines3 itself refuses it)")
    clip_mean = kwargs.get("clip_mean", 2.0)
    if isinstance(clip_mean, bool) or not isinstance(clip_mean, int | float) or not np.isfinite(clip_mean):
        raise refuse(where, f"its clip_mean {clip_mean!r:.40} is not a number")
    n_obs = _box(data.get("observation_space"), "observation", where)
    n_act = _box(data.get("action_space"), "action", where)
    low, high = (_bounds(data["action_space"], key, n_act, where) for key in ("low", "high"))
    return _Spec(family, activation, squash, float(clip_mean), n_obs, low, high)


# --------------------------------------------------------------------------- the network


def _linears(state: dict, prefix: str) -> list[tuple[Any, Any]]:
    """The (weight, bias) of ``prefix.0``, ``prefix.2``, ... (a Sequential of Linear layers with
    an activation between them), in order."""
    layers = []
    while f"{prefix}.{2 * len(layers)}.weight" in state:
        i = 2 * len(layers)
        layers.append((state.get(f"{prefix}.{i}.weight"), state.get(f"{prefix}.{i}.bias")))
    return layers


def _layout(spec: _Spec, state: dict, where: str) -> tuple[list, tuple]:
    """(hidden layers, output layer) of the family's policy net; NeedsUnpickling if the
    state_dict holds any other weights (another architecture)."""
    if spec.family == "actor-critic":
        hidden = _linears(state, "mlp_extractor.policy_net")
        head = (state.get("action_net.weight"), state.get("action_net.bias"))
        used = [
            "mlp_extractor.policy_net.",
            "action_net.",
            "mlp_extractor.value_net.",
            "value_net.",
            "log_std",
        ]
    elif spec.family == "sac":
        hidden = _linears(state, "actor.latent_pi")
        sde = "actor.mu.0.weight" in state  # gSDE with clip_mean > 0: Linear then Hardtanh
        key = "actor.mu.0" if sde else "actor.mu"
        head = (state.get(f"{key}.weight"), state.get(f"{key}.bias"))
        used = ["actor.latent_pi.", "actor.mu.", "actor.log_std", "critic.", "critic_target."]
    else:  # td3: actor.mu is Linear, activation, ..., Linear, Tanh
        layers = _linears(state, "actor.mu")
        if not layers:
            raise refuse(where, "its weights are not those of a TD3 MlpPolicy")
        hidden, head = layers[:-1], layers[-1]
        used = ["actor.mu.", "actor_target.", "critic.", "critic_target."]
    stray = sorted(k for k in state if not any(k == u or k.startswith(u) for u in used))
    if stray:
        raise refuse(where, f"its weights include {', '.join(stray)[:120]}, not of an MlpPolicy")
    return hidden, head


def build(spec: _Spec, state: dict, where: str) -> Model:
    """The deterministic action of the policy described by ``spec`` with weights ``state``."""
    import torch
    from torch import nn

    hidden, head = _layout(spec, state, where)
    modules: list[nn.Module] = []
    size = spec.observation_size
    for weight, bias in [*hidden, head]:
        ok = (
            isinstance(weight, torch.Tensor) and isinstance(bias, torch.Tensor)
            and weight.dtype.is_floating_point and weight.dtype == bias.dtype
            and weight.ndim == 2 and weight.shape[1] == size and bias.shape == (weight.shape[0],)
        )  # fmt: skip
        if not ok:
            raise refuse(where, f"its weights do not chain from {spec.observation_size} observations")
        layer = nn.Linear(size, weight.shape[0], dtype=weight.dtype)
        with torch.no_grad():
            layer.weight.copy_(weight)
            layer.bias.copy_(bias)
        modules += [layer, getattr(nn, spec.activation)()]
        size = weight.shape[0]
    modules.pop()  # no activation after the output layer
    if size != spec.low.shape[0]:
        raise refuse(where, f"its weights give {size} actions, its action space {spec.low.shape[0]}")
    if spec.family == "sac" and "actor.mu.0.weight" in state:
        modules.append(nn.Hardtanh(min_val=-spec.clip_mean, max_val=spec.clip_mean))
    if spec.squash:
        modules.append(nn.Tanh())  # TD3's last layer; SAC's and gSDE's squashing bijector
    net = nn.Sequential(*modules).eval()
    low, high = spec.low, spec.high
    n_obs = spec.observation_size

    def act(obs) -> np.ndarray:
        x = torch.as_tensor(np.asarray(obs)).reshape(-1, n_obs).float()
        with torch.no_grad():
            a = net(x).cpu().numpy().reshape(-1)
        # As stable-baselines3's predict: rescale a squashed action, clip any other.
        return low + (0.5 * (a + 1.0) * (high - low)) if spec.squash else np.clip(a, low, high)

    return Model(act, n_obs, int(low.shape[0]))


# --------------------------------------------------------------------------- together


def load_safely(path: str, raw: bytes | None = None) -> Model:
    """A stable-baselines3 model file, read without unpickling (module docstring).

    ValueError for a file that is no model, NeedsUnpickling (a ValueError naming
    ``--trust-policy-model``) for one the safe reader cannot read; needs torch, imported only
    once the file has passed every check that can be made without it."""
    where = f"--policy-model {path}"
    raw = read_model_file(path) if raw is None else raw
    try:
        archive = zipfile.ZipFile(io.BytesIO(raw))
    except (zipfile.BadZipFile, OSError, ValueError, EOFError):
        raise ValueError(f"{where}: not a stable-baselines3 model (not a zip file)") from None
    try:
        data = json.loads(_member(archive, "data", MAX_DATA_BYTES, where))
    except (UnicodeDecodeError, json.JSONDecodeError, RecursionError):
        raise ValueError(f"{where}: not a stable-baselines3 model (its 'data' is not JSON)") from None
    if not isinstance(data, dict):
        raise ValueError(f"{where}: not a stable-baselines3 model (its 'data' is not a JSON object)")
    spec = read_spec(data, where)
    pth = _member(archive, "policy.pth", MAX_MODEL_BYTES, where)
    _check_state_dict_pickle(pth, where)
    try:
        import torch
    except ImportError:
        raise ValueError(
            f"{where}: reading a model needs torch (docs/rl.md: pip install torch, CPU build)"
        ) from None
    try:
        state = torch.load(io.BytesIO(pth), map_location="cpu", weights_only=True)
    except Exception as exc:  # noqa: BLE001 - torch's refusal (UnpicklingError) or a broken file
        raise refuse(
            where, f"torch cannot load its policy.pth as weights only ({type(exc).__name__})"
        ) from None
    if not isinstance(state, dict) or not all(isinstance(k, str) for k in state):
        raise refuse(where, "its policy.pth is not a state_dict")
    return build(spec, state, where)
