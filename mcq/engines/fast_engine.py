"""The fast engine: the whole training loop in one compiled kernel, bit-identical to the gym engine.

:func:`run_fast` builds the arrays of a run (grid, Q-table, generators, result buffers),
calls :func:`mcq.core.kernel.run_episodes` in resumable chunks of episodes, and assembles the same
:class:`~mcq.core.result.RunResult` as :func:`mcq.engines.gym_engine.run_gym`. A chunk ends at every
snapshot episode (the table is copied between calls) and after at most
:data:`CHUNK_STEPS` steps; a call costs tens of microseconds, so chunking costs no measurable
throughput. ``progress`` is called between chunks; a caller stops the run by raising there.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

from mcq.core.channels import channel_ids
from mcq.core.kernel import evaluate_greedy, run_episodes
from mcq.core.q_table import QTable
from mcq.core.result import Progress, RunResult, Trajectories
from mcq.core.seeding import agent_rng, env_rng, q_init_key
from mcq.core.settings import Settings
from mcq.engines.compile_notice import compile_notice
from mcq.engines.evaluation import NEVER, EvalSchedule, start_positions

__all__ = ["CHUNK_STEPS", "run_fast"]

CHUNK_STEPS = 200_000
"""Steps at most per kernel call: about 10-40 ms, so an interrupted worker stops that soon,
and the progress bar moves."""


def run_fast(settings: Settings, progress: Callable[[Progress], None] | None = None) -> RunResult:
    """Train one agent in the compiled kernel; ``progress(Progress)`` is called between chunks."""
    s_run, s_agent = settings.run, settings.agent
    grid = settings.grid()
    table = QTable(grid.n_states, settings.dense_table, q_init_key(s_run.seed), *s_agent.q_init)
    grid_args = (channel_ids(settings.modality.channels), grid.low, grid.bins, grid.edges, grid.scale)
    agent = (
        float(s_agent.alpha),
        float(s_agent.gamma),
        float(s_agent.goal_reward),
        float(s_agent.epsilon_decay),
        float(s_agent.epsilon_min),
    )
    max_steps, every, n_max = settings.env.max_episode_steps, s_run.record_every, s_run.max_episodes
    schedule = EvalSchedule(settings.eval, s_run.solve_rule)
    starts = start_positions(settings.eval)
    stop_streak = s_run.wins_to_solve  # NEVER once the streak solved a run whose rule is not 'streak'
    env, rng = env_rng(s_run.seed), agent_rng(s_run.seed)
    episodes = (
        np.zeros(n_max, dtype=np.float64),
        np.zeros(n_max, dtype=np.int64),
        np.zeros(n_max, dtype=bool),
        np.zeros(n_max, dtype=np.float64),
    )
    snapshot_at = set(s_run.snapshot_episodes)
    chunk = max(1, CHUNK_STEPS // max_steps)
    stops = sorted({e for e in snapshot_at if e < n_max} | set(range(chunk, n_max, chunk)) | {n_max})
    if schedule.enabled:
        stops = sorted(set(stops) | set(range(settings.eval.every, n_max, settings.eval.every)))

    def table_args():
        return (table.dense, table.keys, table.values, table.visited, table.count, table.key, table.q_low, table.q_high)

    def evaluate(episode):
        t = time.perf_counter()
        won_e = np.zeros(starts.size, dtype=bool)
        lengths_e = np.zeros(starts.size, dtype=np.int64)
        evaluate_greedy(starts, grid_args, table_args(), np.int64(max_steps), won_e, lengths_e)
        schedule.add(episode, won_e, lengths_e, time.perf_counter() - t)

    def call(carry, stop, keep_at=0):
        e0 = int(carry[0])
        rows = (stop // every - e0 // every + 2) * (max_steps + 1)
        kept = stop // every - e0 // every + 1
        record = (
            np.empty(kept, dtype=np.int64),
            np.empty(kept, dtype=np.int64),
            np.empty(rows, dtype=np.float32),
            np.empty(rows, dtype=np.float32),
            np.empty(rows, dtype=np.int8),
        )
        limits = (np.int64(max_steps), np.int64(every), np.int64(stop_streak), np.int64(n_max), np.int64(keep_at))
        carry, table.keys, table.values, n_kept, n_rows = run_episodes(
            env, rng, grid_args, table_args(), agent, limits, carry, np.int64(stop), episodes, record
        )
        ep, rw, x, v, a = record
        return carry, (ep[:n_kept], rw[:n_kept], x[:n_rows], v[:n_rows], a[:n_rows])

    def chunks():
        nonlocal stop_streak
        carry = (np.int64(0), np.int64(0), float(s_agent.epsilon))
        with compile_notice(run_episodes):
            call(carry, 0)  # compiles, or loads from the cache, outside the timed loop
        if schedule.enabled:  # the same for the evaluation
            evaluate_greedy(
                starts[:0], grid_args, table_args(), np.int64(max_steps), np.zeros(0, bool), np.zeros(0, int)
            )
        if progress is not None:
            progress(Progress(0, episodes[0][:0], episodes[3][:0]))  # the bar starts with training
        started = time.perf_counter()
        pending = iter(stops)
        stop = next(pending)
        while True:
            # A call ends at ``stop``, or earlier when the streak first reaches wins_to_solve.
            maybe_eval_stop = schedule.could_stop_at(stop)
            carry, part = call(carry, stop, stop if maybe_eval_stop else 0)
            episode, streak = int(carry[0]), int(carry[1])
            first_solve = streak >= stop_streak
            if episode in snapshot_at and episode == stop:
                snapshots[episode] = table.data()
            if first_solve and s_run.solve_rule != "streak":
                stop_streak = NEVER
            last = episode >= n_max or (first_solve and stop_streak != NEVER)
            if schedule.due(episode, first_solve, last):
                evaluate(episode)
            if maybe_eval_stop and episode == stop and not (stop % every == 0 or first_solve or last or schedule.stop):
                part = _drop_last(part)  # the tentative keep was not the last episode
            parts.append(part)
            if progress is not None:
                progress(Progress(episode, episodes[0][:episode], episodes[3][:episode]))
            if last or schedule.stop:
                break
            if episode == stop:
                stop = next(pending)
        return carry, time.perf_counter() - started - schedule.seconds

    snapshots = {}
    parts = []
    carry, seconds = chunks()
    n = int(carry[0])
    rec_eps, rec_rows, rec_x, rec_v, rec_a = (np.concatenate(cols) for cols in zip(*parts))
    trajectories = Trajectories(
        rec_eps, np.concatenate([[0], np.cumsum(rec_rows)]).astype(np.int64), rec_x, rec_v, rec_a
    )
    return RunResult.from_buffers(
        settings, "fast", n, episodes, table, snapshots, trajectories, seconds, schedule.result(), schedule.seconds
    )


def _drop_last(part):
    """A chunk's recorded trajectories without its last episode."""
    ep, rw, x, v, a = part
    rows = int(rw[-1])
    return ep[:-1], rw[:-1], x[:-rows], v[:-rows], a[:-rows]
