"""Hostile channel models and parameters (issue 19): each gets one line (ScenarioError), never a
traceback, a silent misreading, or code run at a file's request."""

import numpy as np
import pytest
from click.testing import CliRunner

from relaysim.channel_models import TabulatedModel, build_channel, create
from relaysim.cli import cli
from relaysim.errors import ScenarioError
from relaysim.loading import load_scenario

from .conftest import ROOT

BASE = ROOT / "scenarios" / "paper-s2.yaml"
HERE = "tests.test_hostile_channels"
CALLED = []


def made(**kw):
    """A callable, not a channel model class: calling it would record the call."""
    CALLED.append(kw)


class Flat(TabulatedModel):
    earth = "flat"
    step_m = 100_000.0
    max_distance_m = 1_000_000.0

    def loss_db(self, d_km, h_1_m, h_2_m, f_mhz, p):
        return np.full((len(d_km), len(p)), 150.0)


class NegInf(Flat):
    def loss_db(self, d_km, h_1_m, h_2_m, f_mhz, p):
        loss = super().loss_db(d_km, h_1_m, h_2_m, f_mhz, p)
        loss[3] = -np.inf
        return loss


class Complex(Flat):
    def loss_db(self, d_km, h_1_m, h_2_m, f_mhz, p):
        return super().loss_db(d_km, h_1_m, h_2_m, f_mhz, p) + 1j


class Words(Flat):
    def loss_db(self, d_km, h_1_m, h_2_m, f_mhz, p):
        return [["loud"] * len(p)] * len(d_km)


class NanPercent(Flat):
    percentages = (float("nan"),)


class _Table(Flat):
    D = P = LOSS = None

    def loss_table(self, pairs, f_mhz, progress=None):
        loss = self.LOSS if self.LOSS is not None else np.full((len(pairs), len(self.D), len(self.P)), 150.0)
        return self.D, self.P, loss


class InfDistance(_Table):
    D, P = np.array([0.0, 1.0, np.inf]), np.array([50.0])


class NanDistance(_Table):
    D, P = np.array([0.0, np.nan, 2.0]), np.array([50.0])


class NanPercentTable(_Table):
    D, P = np.array([0.0, 1.0, 2.0]), np.array([np.nan])


class StringTable(_Table):
    D, P, LOSS = np.array([0.0, 1.0]), np.array([50.0]), "xx"


class Donut(Flat):
    earth = "donut"


class HorizonWord(Flat):
    horizon_cut = "no"


def scenario(model, *extra):
    return load_scenario(
        BASE, [f"channel.model={model}", "duration.control_periods=200", *extra], imports={model}
    )


def test_the_well_formed_model_builds():  # the control: the others differ from it in one thing
    table = build_channel(scenario(f"{HERE}:Flat")).table
    assert table.d_m[-1] == 1_000_000.0 and np.isfinite(table.snr_db).all()


@pytest.mark.parametrize(
    "model, words",
    [
        ("NegInf", "never NaN or -inf"),  # was read as no signal
        ("Complex", "real numbers"),  # was cast to real with a warning
        ("Words", "real numbers"),
        ("NanPercent", "percentages must ascend"),  # was accepted
        ("InfDistance", "distances must ascend"),  # was a traceback (OverflowError)
        ("NanDistance", "distances must ascend"),  # was accepted
        ("NanPercentTable", "percentages must ascend"),  # was accepted
        ("StringTable", "real numbers"),  # was a traceback (ValueError)
        ("Donut", "earth must be 'flat' or 'sphere'"),  # was a flat Earth
        ("HorizonWord", "horizon_cut must be true or false"),  # was bool('no'): true
    ],
)
def test_a_malformed_model_is_refused_in_one_line(model, words):
    with pytest.raises(ScenarioError, match=words) as info:
        build_channel(scenario(f"{HERE}:{model}"))
    assert "\n" not in str(info.value)


def test_a_callable_that_is_not_a_model_class_is_never_called():
    # a file could otherwise ask for subprocess:run with model_params {args: ..., shell: true}
    CALLED.clear()
    s = scenario(f"{HERE}:made", "channel.model_params={args: x}")
    with pytest.raises(ScenarioError, match="not a channel model class"):
        create(s)
    assert CALLED == []


def test_p528_polarization_must_be_a_name():
    pytest.importorskip("p528")
    with pytest.raises(ScenarioError, match=r"polarization must be one of .*got \['v'\]"):
        create(load_scenario(BASE, ["channel.model=p528", "channel.model_params={polarization: [v]}"]))


def test_validate_checks_the_channel_model():
    result = CliRunner().invoke(cli, ["validate", str(BASE), "--set", "channel.model=nope"])
    assert result.exit_code != 0 and "unknown channel model 'nope'" in str(result.output) + str(
        result.exception
    )


def test_a_file_or_set_cannot_import_a_channel_model(tmp_path):
    """channel.model as module:Class imports the module (runs its code): a file or --set may name
    only registered models; --channel-model on the command line may name a class."""
    from relaysim.errors import ScenarioError

    evil = tmp_path / "evil.yaml"
    evil.write_text(f"extends: {BASE}\nchannel: {{model: 'os:system'}}\n")
    with pytest.raises(
        ScenarioError, match=r"channel\.model: 'os:system' would import code.*--channel-model os:system"
    ):
        load_scenario(evil)
    with pytest.raises(ScenarioError, match="would import code"):
        load_scenario(BASE, ["channel.model=tests.test_channel_models:FreeSpace"])
    ok = load_scenario(BASE, ["channel.model=tests.test_channel_models:FreeSpace"],
                       imports={"tests.test_channel_models:FreeSpace"})  # fmt: skip
    assert ok.channel.model == "tests.test_channel_models:FreeSpace"
    assert load_scenario(BASE, ["channel.model=p528"]).channel.model == "p528"  # registered: fine


def test_the_command_line_can_ask_for_a_module_channel_model(tmp_path):
    from .conftest import run_cli

    refused = run_cli(
        "run", str(BASE), "--set", "channel.model=subprocess:run", "--out", str(tmp_path), cwd=tmp_path
    )
    assert (
        refused.returncode == 1
        and "would import code" in refused.stderr
        and "Traceback" not in refused.stderr
    )
    asked = run_cli("validate", str(BASE), "--channel-model", "tests.test_channel_models:FreeSpace", cwd=ROOT)
    assert asked.returncode == 0, asked.stderr
