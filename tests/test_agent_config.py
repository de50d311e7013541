"""AgentConfig: paper defaults, validation messages, round trip through a dict."""

import dataclasses

import pytest

from av_agent import DEFAULT_OBS_SCALE, AgentConfig, AgentError


def test_defaults_are_the_papers() -> None:
    cfg = AgentConfig()
    assert (cfg.gamma, cfg.hidden, cfg.replay_trials, cfg.iterations) == (0.9, 32, 20, 100)
    assert cfg.target == "q" and cfg.shared_init is True
    assert cfg.learning_rate == 1e-3
    assert cfg.obs_scale == DEFAULT_OBS_SCALE and len(cfg.obs_scale) == 9


@pytest.mark.parametrize("kwargs, message", [
    ({"gamma": 1.5}, "'gamma' must be in (0, 1] (got 1.5)"),
    ({"gamma": 0.0}, "'gamma' must be in (0, 1] (got 0.0)"),
    ({"gamma": float("nan")}, "'gamma' must be a finite number (got nan)"),
    ({"learning_rate": -1e-3}, "'learning_rate' must be > 0 (got -0.001)"),
    ({"hidden": 0}, "'hidden' must be an integer >= 1 (got 0)"),
    ({"replay_trials": 2.5}, "'replay_trials' must be an integer >= 1 (got 2.5)"),
    ({"iterations": True}, "'iterations' must be an integer >= 1 (got True)"),
    ({"target_sync": 0}, "'target_sync' must be an integer >= 1 (got 0)"),
    ({"target": "x"}, "unknown target 'x'; available: q, mc, td"),
    ({"obs_scale": (1.0,) * 8}, "'obs_scale' must have 9 values (got 8)"),
    ({"obs_scale": (1.0,) * 8 + (0.0,)}, "'obs_scale[8]' must be finite and > 0 (got 0.0)"),
    ({"shared_init": 1}, "'shared_init' must be a bool (got 1)"),
])
def test_bad_values_are_refused_with_the_setting_named(kwargs: dict, message: str) -> None:
    with pytest.raises(AgentError) as err:
        AgentConfig(**kwargs)
    assert str(err.value) == message


def test_keyword_only_frozen_and_hashable() -> None:
    with pytest.raises(TypeError):
        AgentConfig(0.9)  # type: ignore[misc]
    cfg = AgentConfig(obs_scale=[100.0] * 9)  # any sequence, stored as a tuple
    assert cfg.obs_scale == (100.0,) * 9
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.gamma = 0.5  # type: ignore[misc]
    assert hash(cfg) == hash(dataclasses.replace(cfg))


def test_dict_round_trip_and_unknown_keys() -> None:
    cfg = AgentConfig(target="td", target_sync=7, shared_init=False)
    assert AgentConfig.from_dict(cfg.to_dict()) == cfg
    with pytest.raises(AgentError, match="unknown agent setting.*'gamm'.*available: gamma"):
        AgentConfig.from_dict({"gamm": 0.9})
