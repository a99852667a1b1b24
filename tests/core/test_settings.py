import pytest

from mcq.config.schema import settings_from_dict
from mcq.core.settings import ConfigError


@pytest.mark.parametrize("group", ["fm0", "fm1", "fm2", "fm3", "fm4", "fm4_paper"])
def test_every_modality_group_composes_and_validates(compose, group):
    s = settings_from_dict(compose(f"modality={group}"))
    assert s.modality.label == group
    assert s.grid().low.size == len(s.modality.channels)


def test_defaults_are_the_papers(compose):
    s = settings_from_dict(compose())
    a = s.agent
    assert (a.alpha, a.gamma, a.epsilon, a.epsilon_decay, a.q_init) == (0.1, 0.95, 0.95, 0.35, (0.0, 2.0))
    assert s.discretizer.bins == (10, 10) and s.run.max_episodes == 10000 and s.run.wins_to_solve == 10


@pytest.mark.parametrize(
    "override, key, fragment",
    [
        ("agent.alpha=0", "agent.alpha", "0 < alpha <= 1"),
        ("agent.alpha=1.5", "agent.alpha", "0 < alpha <= 1"),
        ("agent.gamma=-0.1", "agent.gamma", "0 <= gamma <= 1"),
        ("agent.epsilon=2", "agent.epsilon", "0 <= epsilon <= 1"),
        ("agent.epsilon_decay=0", "agent.epsilon_decay", "0 < epsilon_decay <= 1"),
        ("agent.epsilon_decay=1.01", "agent.epsilon_decay", "0 < epsilon_decay <= 1"),
        ("discretizer.bins=0", "discretizer.bins", ">= 1"),
        ("discretizer.bins=[10,10,10]", "discretizer.bins", "one per channel"),
        ("modality.channels=[x,w]", "modality.channels", "unknown channel 'w'"),
        ("run.max_episodes=0", "run.max_episodes", ">= 1"),
        ("discretizer.bounds=tight", "discretizer.bounds", "physical, paper"),
        ("+agent.beta=1", "agent.beta", "unknown config key"),
        ("+foo=1", "foo", "unknown config key"),
    ],
)
def test_bad_values_name_key_value_and_what_is_allowed(compose, override, key, fragment):
    with pytest.raises(ConfigError) as err:
        settings_from_dict(compose(override))
    assert err.value.key == key
    msg = str(err.value)
    assert msg.startswith(f"{key}=") and fragment in msg and "\n" not in msg


def test_explicit_dense_table_over_budget_is_refused(compose):
    with pytest.raises(ConfigError, match="agent.table=dense .* agent.max_table_mb"):
        settings_from_dict(compose("modality=fm3", "discretizer.bins=25", "agent.table=dense"))


def test_table_kind_follows_the_budget(compose):
    assert settings_from_dict(compose("modality=fm0")).dense_table
    assert not settings_from_dict(compose("modality=fm3", "discretizer.bins=25")).dense_table
    assert not settings_from_dict(compose("agent.table=sparse")).dense_table
    tiny = settings_from_dict(compose("modality=fm1", "agent.max_table_mb=0.001"))
    assert not tiny.dense_table


def test_a_grid_too_large_for_64_bit_state_indices_is_refused(compose):
    with pytest.raises(ConfigError, match="discretizer.bins=.*overflow a 64-bit state index"):
        settings_from_dict(compose("modality=fm3", "discretizer.bins=2000"))
    assert settings_from_dict(compose("modality=fm3", "discretizer.bins=1000")).n_states == 1000**6
