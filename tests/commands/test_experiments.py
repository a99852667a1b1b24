"""The paper's experiments as Hydra overlays: composed, validated and their sweeps checked."""

import pytest
from hydra.core.override_parser.overrides_parser import OverridesParser

from mcq.commands.run import main
from mcq.config.schema import settings_from_dict

NAMES = {"exp1": "exp1_grid", "exp2": "exp2_decay", "exp3": "exp3_modalities"}


def _sweep(cfg) -> dict[str, list[str]]:
    """The overlay's hydra.sweeper.params, each expanded to its values."""
    parser = OverridesParser.create()
    out = {}
    for key, value in cfg["hydra"]["sweeper"]["params"].items():
        (o,) = parser.parse_overrides([f"{key}={value}"])
        out[key] = [str(v) for v in o.sweep_string_iterator()]
    return out


def _compose_with_hydra(name, *overrides):
    from hydra import compose, initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra
    from omegaconf import OmegaConf

    from mcq.commands.run import CONF_DIR
    from mcq.config.schema import register_configs

    register_configs()  # the schema and the modality presets (a test process may not have run a command yet)
    GlobalHydra.instance().clear()
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        cfg = compose("config", overrides=[f"+experiment={name}", *overrides], return_hydra_config=True)
        # only the sweep is resolved: the rest of hydra's node needs a running job
        return {"hydra": {"sweeper": {"params": OmegaConf.to_container(cfg.hydra.sweeper.params, resolve=True)}}}


@pytest.mark.parametrize("short, long", NAMES.items())
def test_short_and_long_names_compose_the_same_validated_config(compose, short, long):
    a, b = compose(f"+experiment={short}"), compose(f"+experiment={long}")
    assert a == b
    s = settings_from_dict(a)
    assert a["seeds"] == 20
    assert dict(s.tracking.tags) == {"experiment": short}
    assert s.run.max_episodes == 10000 and s.agent.epsilon == 0.95


@pytest.mark.parametrize("short", NAMES)
def test_the_sweep_runs_every_seed(short):
    cfg = _compose_with_hydra(short, "seeds=3")
    assert _sweep(cfg)["run.seed"] == ["0", "1", "2"]
    assert _sweep(_compose_with_hydra(short))["run.seed"] == [str(i) for i in range(20)]


def test_exp1_is_a_grid_of_four_parameters_with_the_papers_best_values_at_the_ends():
    sweep = _sweep(_compose_with_hydra("exp1"))
    bins, alpha, gamma, decay = (
        sorted(map(float, sweep[k])) for k in ("discretizer.bins", "agent.alpha", "agent.gamma", "agent.epsilon_decay")
    )
    assert all(len(v) >= 2 for v in (bins, alpha, gamma, decay))
    assert bins[0] == 10 and alpha[-1] == 0.2 and gamma[-1] == 0.95 and decay[-1] == 0.35


def test_exp2_covers_the_papers_decays_with_its_parameters(compose):
    sweep = _sweep(_compose_with_hydra("exp2"))
    assert {0.35, 0.5, 0.9, 0.99, 0.999} <= set(map(float, sweep["agent.epsilon_decay"]))
    a = settings_from_dict(compose("+experiment=exp2")).agent
    assert (a.alpha, a.gamma, a.epsilon) == (0.1, 0.95, 0.95)


def test_exp3_sets_every_modality_and_the_paper_codes_fm4_at_10_and_25_bins(compose):
    sweep = _sweep(_compose_with_hydra("exp3"))
    assert sweep["modality"] == ["fm0", "fm1", "fm2", "fm3", "fm4", "fm4_paper"]
    assert sweep["discretizer.bins"] == ["10", "25"]
    for m in sweep["modality"]:
        s = settings_from_dict(compose("+experiment=exp3", f"modality={m}", "discretizer.bins=25"))
        a = s.agent
        assert (a.alpha, a.gamma, a.epsilon, a.epsilon_decay) == (0.1, 0.95, 0.95, 0.35)
        assert s.run.max_episodes == 10000


def test_seeds_must_be_a_positive_integer(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(["-m", "+experiment=exp3", "seeds=0"]) == 2
    assert "seeds=0 is not allowed; allowed: an integer >= 1" in capsys.readouterr().err
    assert main(["seeds=3"]) == 2  # only an experiment overlay defines seeds
    assert "seeds=3 is not allowed" in capsys.readouterr().err
    assert not (tmp_path / "mlflow.db").exists()
