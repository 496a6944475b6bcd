"""agents.cli: the one key=value parser of the commands that are not Hydra apps."""

from __future__ import annotations

from dataclasses import dataclass, field

import pytest

from agents import cli

KEYS = {"run_dir": str, "n": int, "x": float, "flag": bool, "goals": list[float]}


def test_typed_values_and_the_last_repeat_wins():
    got = cli.parse(["run_dir=a b", "n=3", "+x=1e-3", "flag=Yes", "goals=[-10, 0,10]",
                     "n=4"], KEYS)
    assert got == {"run_dir": "a b", "n": 4, "x": 0.001, "flag": True,
                   "goals": [-10.0, 0.0, 10.0]}
    assert cli.parse(["goals=1,2", "flag=off"], KEYS) == {"goals": [1.0, 2.0], "flag": False}
    assert cli.parse(["goals=[]"], KEYS) == {"goals": []}
    assert cli.parse([], KEYS) == {}


@pytest.mark.parametrize("argv, needle", [
    (["run_dir"], "'run_dir': not key=value"),
    (["fleg=1"], "unknown key 'fleg' (did you mean flag?)"),
    (["bogus=3"], "unknown key 'bogus'; keys: flag, goals, n, run_dir, x"),
    (["run_dir="], "run_dir needs a value"),
    (["n=2.5"], "bad value for n: '2.5' (not an integer)"),
    (["x=fast"], "bad value for x: 'fast' (not a number)"),
    (["flag=maybe"], "bad value for flag: 'maybe' (not a boolean: use true or false)"),
    (["goals=[1,a]"], "bad value for goals: '[1,a]' (item 'a': not a number)"),
    (["n=1"], "missing run_dir=..."),
])
def test_a_bad_argument_is_named(argv, needle):
    with pytest.raises(cli.UsageError) as info:
        cli.parse(argv, KEYS, required=("run_dir",))
    assert needle in str(info.value)
    assert isinstance(info.value, ValueError)


@dataclass
class Inner:
    budget: int = 10
    sigma: float = 0.5

    def __post_init__(self):
        if self.budget < 1:
            raise ValueError(f"budget must be >= 1, got {self.budget}")


@dataclass
class Options:
    path: str = ""
    fast: bool = False
    values: list[float] = field(default_factory=lambda: [1.0])
    inner: Inner = field(default_factory=Inner)


def test_a_dataclass_gives_the_keys_dotted_for_nested_ones():
    assert cli.dataclass_keys(Options) == {"path": str, "fast": bool, "values": list[float],
                                           "inner.budget": int, "inner.sigma": float}
    opt = cli.parse_dataclass(["path=p", "inner.budget=3", "values=[2,3]"], Options)
    assert opt == Options(path="p", values=[2.0, 3.0], inner=Inner(budget=3))
    assert cli.parse_dataclass([], Options) == Options()
    with pytest.raises(ValueError, match="budget must be >= 1"):  # the dataclass's own check
        cli.parse_dataclass(["inner.budget=0"], Options)
    with pytest.raises(cli.UsageError, match="unknown key 'inner.bogus'"):
        cli.parse_dataclass(["inner.bogus=0"], Options)
    with pytest.raises(cli.UsageError, match="missing path="):
        cli.parse_dataclass(["fast=true"], Options, required=("path",))


def test_the_commands_share_it():
    from agents import ablation, optimal

    assert optimal.parse_args(["run_dir=r", "cma.budget=24", "fig11_vertical_deg=[-10,0,10]",
                               "progress=false"]).cma.budget == 24
    with pytest.raises(cli.UsageError, match="did you mean n_chained"):
        optimal.parse_args(["run_dir=r", "n_chaned=3"])
    assert optimal.parse_args(["run_dir=r", "nthread=2"]).nthread == 2
    with pytest.raises(ValueError, match="nthread"):
        optimal.parse_args(["run_dir=r", "nthread=-1"])
    with pytest.raises(ValueError, match="horizon_factor"):
        optimal.parse_args(["run_dir=r", "horizon_factor=0"])
    assert ablation.split_override is cli.split_override
    assert cli.split_override("+reward.lambda_f=2") == ("reward.lambda_f", "2")
    assert cli.split_override("~seed") == ("seed", "")
