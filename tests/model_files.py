"""stable-baselines3 model files made by hand, without torch or stable-baselines3: the zip's
``data`` JSON as stable-baselines3 2.x writes it, and a ``policy.pth`` in torch's zip format
holding any pickle (tests of the safe reader, strategies/sb3_safe.py)."""

from __future__ import annotations

import base64
import io
import json
import pickle
import zipfile
from collections import OrderedDict

BOX = "<class 'gymnasium.spaces.box.Box'>"


class Opener:
    """Unpickled, it opens (so creates) ``path`` for writing: code a model file must not run."""

    def __init__(self, path) -> None:
        self.path = str(path)

    def __reduce__(self):
        return (open, (self.path, "w"))


def reference(module: str, name: str) -> bytes:
    """A protocol-2 pickle of a reference to ``module.name`` (no import needed to write it)."""
    return b"\x80\x02c" + f"{module}\n{name}\n".encode() + b"q\x00."


def serialized(blob: bytes) -> dict:
    return {":type:": "<class 'abc.ABCMeta'>", ":serialized:": base64.b64encode(blob).decode()}


def torch_file(data_pkl: bytes) -> bytes:
    """A torch zip-format file whose pickle is ``data_pkl`` (no tensor storages)."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as z:
        z.writestr("archive/data.pkl", data_pkl)
        z.writestr("archive/version", "3\n")
        z.writestr("archive/byteorder", "little")
    return buf.getvalue()


def data_json(
    n_obs: int = 12,
    n_act: int = 1,
    policy_class: bytes | None = None,
    policy_kwargs: dict | None = None,
    low: str | None = None,
    high: str | None = None,
) -> dict:
    """The ``data`` of a PPO MlpPolicy model (the fields the safe reader reads)."""
    cls = policy_class or reference("stable_baselines3.common.policies", "ActorCriticPolicy")
    space = {":type:": BOX, ":serialized:": "", "dtype": "float32"}
    return {
        "policy_class": {**serialized(cls), "__module__": "stable_baselines3.common.policies"},
        "policy_kwargs": policy_kwargs or {},
        "use_sde": False,
        "observation_space": {**space, "_shape": [n_obs], "low": "[-1.]", "high": "[1.]"},
        "action_space": {
            **space,
            "_shape": [n_act],
            "low": low or "[" + " ".join(["-1."] * n_act) + "]",
            "high": high or "[" + " ".join(["1."] * n_act) + "]",
        },
    }


def model_zip(path, data: dict | None = None, policy_pth: bytes | None = None) -> str:
    """Write a stable-baselines3-like model zip; its policy.pth holds an empty OrderedDict by
    default (what a safe reader accepts before torch is needed)."""
    pth = policy_pth if policy_pth is not None else torch_file(pickle.dumps(OrderedDict(), protocol=2))
    with zipfile.ZipFile(path, "w") as z:
        z.writestr("data", json.dumps(data if data is not None else data_json()))
        z.writestr("policy.pth", pth)
        z.writestr("pytorch_variables.pth", torch_file(pickle.dumps({}, protocol=2)))
        z.writestr("_stable_baselines3_version", "2.9.2")
    return str(path)
