"""mcq's sweeper composes each job from a cache: the configs must equal Hydra's own, job by job."""

import pytest
from hydra._internal.config_loader_impl import ConfigLoaderImpl
from hydra._internal.utils import create_config_search_path
from hydra.core.utils import JobRuntime
from hydra.errors import ConfigCompositionException
from hydra.types import RunMode
from hydra_plugins.mcq_sweeper.cached_sweeper import CachedSweepConfigLoader
from omegaconf import OmegaConf

from mcq.config.schema import CONF_DIR, register_configs

# In this order: the cache is filled and reused, groups change between jobs and back.
JOBS = [
    ["modality=fm0", "discretizer.bins=10", "run.seed=0"],
    ["modality=fm0", "discretizer.bins=10", "run.seed=1"],
    ["modality=fm3", "discretizer.bins=25", "run.seed=0"],
    ["modality=fm0", "discretizer.bins=[20,10]", "run.seed=2"],
    ["run.seed=3", "+tracking.tags.note=x", "agent.q_init=[0,1]"],
    ["run.seed=4", "agent={alpha: 0.3}", "hydra.job.chdir=true"],
    ["modality=fm4_paper", "~tracking.tags.experiment", "run.seed=5"],
]


@pytest.fixture(scope="module")
def loaders():
    register_configs()
    JobRuntime.instance().set("name", "mcq")
    path = create_config_search_path(str(CONF_DIR))
    hydra_loader = ConfigLoaderImpl(config_search_path=path)
    master = hydra_loader.load_configuration("config", ["+experiment=exp3"], run_mode=RunMode.MULTIRUN)
    return master, hydra_loader, CachedSweepConfigLoader(path)


@pytest.mark.slow  # 14 compositions: seconds
def test_every_job_gets_the_config_hydra_composes(loaders):
    master, hydra_loader, cached = loaders
    for job in JOBS:
        job = ["+experiment=exp3", *job]  # the command line's overrides come with every job
        expected = OmegaConf.to_container(hydra_loader.load_sweep_config(master, list(job)))
        got = cached.load_sweep_config(master, list(job))
        assert OmegaConf.to_container(got) == expected, job
        assert OmegaConf.is_struct(got) and OmegaConf.to_yaml(got) == OmegaConf.to_yaml(OmegaConf.create(expected))
    # one composition per distinct choice of groups and hydra overrides, not one per job
    assert len(cached._composed) == 5


def test_a_bad_value_fails_as_in_hydra(loaders):
    master, hydra_loader, cached = loaders
    for loader in (hydra_loader, cached):
        with pytest.raises(ConfigCompositionException, match="agent.alpha"):
            loader.load_sweep_config(master, ["agent.alpha=fast"])


def test_the_sweeper_is_built_after_hydra_scans_its_plugins_again():
    from hydra.core.singleton import Singleton
    from hydra_plugins.mcq_sweeper.cached_sweeper import CachedSweeper

    register_configs()
    Singleton.set_state(Singleton.get_state())  # as joblib's workers do: the plugin scan runs again
    assert CachedSweeper(max_batch_size=None).basic.max_batch_size is None


def test_the_check_and_the_sweeper_compose_once_per_choice_of_config_groups(monkeypatch, tmp_path, capsys):
    """Four jobs over two modalities: mcq's up-front check composes each modality once, and so
    does the sweeper (for Hydra's batch check and the launch), through the one loader."""
    from hydra._internal.config_loader_impl import ConfigLoaderImpl

    from mcq.commands.run import main

    composed = []
    real = ConfigLoaderImpl.load_sweep_config

    def counted(self, master_config, sweep_overrides):
        composed.append(tuple(sweep_overrides))
        return real(self, master_config, sweep_overrides)

    monkeypatch.setattr(ConfigLoaderImpl, "load_sweep_config", counted)
    monkeypatch.chdir(tmp_path)
    args = ["-m", "run.seed=0,1", "modality=fm0,fm3", "run.max_episodes=3", "tracking.enabled=false"]
    assert main([*args, "hydra/launcher=basic"]) == 0, capsys.readouterr().err
    assert sorted(composed) == [("modality=fm0",), ("modality=fm0",), ("modality=fm3",), ("modality=fm3",)]
