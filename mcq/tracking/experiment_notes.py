"""What an MLflow experiment written by mcq says about itself: its kind tag and its description.

MLflow 3 opens an experiment on its GenAI pages unless told it holds model training. The
experiment tag ``mlflow.experimentKind`` is how the MLflow UI records that (its own "experiment
type" selector writes it), so mcq sets it on every experiment it creates or opens. MLflow
3.18's UI, though, follows its browser-wide "GenAI / Machine learning" switch (and a
``?workflowType=machine_learning`` in the address) before the tag; the README says where to
click. The description (``mlflow.note.content``, shown above the runs table; its first line, plain
text, is the experiment list's *Description* column) tells a
person what the runs hold and which columns to add, since the UI shows no metric columns
by default. The same columns come ready as a shared view: the UI's *Share* button stores a
view in the experiment tag ``mlflow.sharedViewState.<key>`` and opens it for
``?viewStateShareKey=<key>``; mcq writes one under the key ``mcq`` (:data:`VIEW_KEY`).
"""

from __future__ import annotations

import json

__all__ = ["KIND_TAG", "NOTE_TAG", "TRAINING_KIND", "VIEW_KEY", "experiment_tags", "runs_link", "NOTES", "COLUMNS"]

KIND_TAG = "mlflow.experimentKind"
NOTE_TAG = "mlflow.note.content"
#: The value MLflow's UI writes for "Machine learning" (as opposed to ``genai_development``).
TRAINING_KIND = "custom_model_development"
VIEW_TAG_PREFIX = "mlflow.sharedViewState."
VIEW_KEY = "mcq"

_TRAINING = """\
Training runs of mcq (python -m mcq): tabular Q-learning on MountainCar-v0, one run per
configuration and seed, named `s<seed>-<modality>` plus the learning parameters that differ from
the defaults (`s3-fm3-a0.2`: seed 3, FM3, alpha 0.2).

- These columns come ready with `viewStateShareKey=mcq` in the page's address (mcq's shared view).
- Add as columns (*Columns* button): metrics `solved`, `episodes_to_solve`, `max_win_streak`,
  `mean_reward_before_solve`, `reward_mean`; params `run.seed`, `modality.name`,
  `discretizer.bins`, `agent.alpha`, `agent.epsilon_decay`; tag `experiment` (exp1-exp3 overlays).
- Charts (step = episode): `episode_reward`, `window_reward_mean` / `_min` / `_max`, `epsilon`.
- A run's *Artifacts*: `figures/` (Q-table evolution, trajectories, reward, epsilon),
  `config.yaml`, `episodes.npz`, `q_table.npz`, `trajectories.npz`.
"""

_STUDIES = """\
Optuna studies of mcq (python -m mcq.study): one parent run per study (tag `mcq.kind=study`)
with one nested child run per trial (expand the parent's row to see them).

- Add as columns: metrics `objective`, `best_value`, `paper_value`, `n_complete`, `n_pruned`;
  tags `optuna.state`, `optuna.study`.
- A parent's *Artifacts*: `best.json`, `summary.txt` and Optuna's figures.
"""

_REPORTS = """\
Reports of mcq (python -m mcq.report): one run per report, kept apart from the training runs
it read. Its *Artifacts* hold `report/index.html` (the page, figures embedded), `report/figures/`
and `report/report.json`.

- Add as columns: metrics `runs`, `claims_holds`, `claims_does_not_hold`, `claims_inconclusive`;
  tags `report_of`, `claim.*` (each claim's verdict).
"""

_OTHER = """\
Runs written by mcq (tabular Q-learning on MountainCar-v0). Training runs are named
`s<seed>-<modality>` plus the parameters that differ from the defaults; add the metrics
`solved`, `episodes_to_solve` and `mean_reward_before_solve` as columns (*Columns* button).
"""

#: The description of each experiment mcq writes by default (``tracking.experiment`` of the
#: training, study and report commands); any other name gets the general one.
NOTES = {"mcq": _TRAINING, "mcq-studies": _STUDIES, "mcq-reports": _REPORTS}


_TRAINING_COLUMNS = {
    "metrics": ["solved", "episodes_to_solve", "max_win_streak", "mean_reward_before_solve", "reward_mean"],
    "params": ["run.seed", "modality.name", "discretizer.bins", "agent.alpha", "agent.epsilon_decay"],
    "tags": ["experiment"],
}
#: The runs table's columns of each experiment's shared view (the notes above name the same).
COLUMNS = {
    "mcq": _TRAINING_COLUMNS,
    "mcq-studies": {
        "metrics": ["objective", "best_value", "paper_value", "n_complete", "n_pruned"],
        "tags": ["optuna.study", "optuna.state"],
    },
    "mcq-reports": {
        "metrics": ["runs", "claims_holds", "claims_does_not_hold", "claims_inconclusive"],
        "tags": ["report_of"],
    },
}


def _view(columns: dict[str, list[str]]) -> str:
    """A runs-table view as MLflow's UI stores a shared one: column keys are ``<kind>.`<name>```."""
    selected = [f"{kind}.`{name}`" for kind, names in columns.items() for name in names]
    return json.dumps({"selectedColumns": selected, "orderByKey": "attributes.start_time", "orderByAsc": False})


def experiment_tags(name: str) -> dict[str, str]:
    """Tags of the experiment ``name``: its kind (training, never GenAI), its description and its view."""
    return {
        KIND_TAG: TRAINING_KIND,
        NOTE_TAG: NOTES.get(name, _OTHER),
        VIEW_TAG_PREFIX + VIEW_KEY: _view(COLUMNS.get(name, _TRAINING_COLUMNS)),
    }


def runs_link(experiment_id: str, server: str = "http://127.0.0.1:5000") -> str:
    """The address of the experiment's runs table in MLflow's UI, in training mode, mcq's columns shown."""
    return f"{server}/#/experiments/{experiment_id}/runs?workflowType=machine_learning&viewStateShareKey={VIEW_KEY}"
