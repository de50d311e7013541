"""`moodcross run`: the whole study into a run directory, participants in worker processes
(or Ray tasks), every finished trial on disk as it happens, resumable after any kill.

Run directory:
    config.toml      the resolved configuration (a resume must match it)
    manifest.json    versions, seed, start/end time, wall time, status
    parts/           per-participant records as they are written (pNNN.trials.csv, ...)
    checkpoints/     both models of each participant (pNNN.pt)
    trials.csv, decisions.csv   the final tables, once every participant is done
    report/          figures, statistics and claims (moodcross report)
"""

from __future__ import annotations

import json
import logging
import multiprocessing as mp
import os
import platform
import shutil
import sys
import time
import traceback
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path

from moodcross.config import (
    ConfigError,
    RunSettings,
    StudyConfig,
    apply_overrides,
    diff_configs,
    load_config,
    parse_config,
    to_toml,
)
from moodcross.errors import MoodcrossError
from moodcross.records import (
    checkpoint_path,
    is_done,
    mark_done,
    merge_parts,
    part_paths,
    read_lines,
)
from moodcross.session import ParticipantFailed, ResumingWriter, run_participant, study_network

_progress_queue = None  # set in each worker process by _init_worker


@dataclass(frozen=True)
class Failure:
    participant: int
    message: str
    detail: str = ""  # a traceback, for errors that are not a user's mistake


# -- one participant, in whatever process runs it ------------------------------------------

def _init_worker(queue) -> None:
    global _progress_queue
    _progress_queue = queue


def _tick() -> None:
    if _progress_queue is not None:
        _progress_queue.put(1)


def participant_job(config: StudyConfig, participant: int, run_dir: str) -> Failure | None:
    """Run one participant into `run_dir`'s part files (process backend)."""
    run = Path(run_dir)
    writer = None
    try:
        writer = ResumingWriter(run, participant)
        agent = run_participant(config, participant, writer, tick=_tick)
        writer.close()
        writer = None
        checkpoint = checkpoint_path(run, participant)
        checkpoint.parent.mkdir(parents=True, exist_ok=True)
        agent.save(checkpoint)
        mark_done(run, participant, *_counts(run, participant))
    except Exception as exc:  # reported per participant; the other participants go on
        cause = exc.__cause__ if isinstance(exc, ParticipantFailed) else exc
        user = isinstance(cause, MoodcrossError) or type(cause).__module__.startswith(
            ("sumo_net", "drivers", "av_agent"))
        detail = "" if user else "".join(traceback.format_exception(cause))
        message = str(exc) if isinstance(exc, ParticipantFailed) else \
            f"participant {participant}: {type(exc).__name__}: {exc}"
        return Failure(participant, message, detail)
    finally:
        if writer is not None:
            writer.close()
    return None


def _counts(run: Path, participant: int) -> tuple[int, int]:
    """Trial and decision rows now in a participant's part files."""
    trials, decisions, _ = part_paths(run, participant)
    return len(read_lines(trials)), len(read_lines(decisions))


def participant_rows(config: StudyConfig, participant: int) -> tuple[list, list, bytes]:
    """Run one participant and return its rows and checkpoint (Ray backend: the task may
    run on another machine, so it returns everything instead of writing files)."""
    import tempfile

    class Collect:
        def __init__(self) -> None:
            self.trials: list = []
            self.decisions: list = []

        def write_trial(self, trial_row, decision_rows) -> None:
            self.trials.append(tuple(trial_row))
            self.decisions.extend(tuple(r) for r in decision_rows)

    sink = Collect()
    agent = run_participant(config, participant, sink)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "agent.pt"
        agent.save(path)
        return sink.trials, sink.decisions, path.read_bytes()


# -- the run directory -----------------------------------------------------------------------

def default_out(config: StudyConfig) -> Path:
    """runs/<network>-<driver>-seed<N>, with -2, -3, ... appended if that exists already."""
    net = Path(config.network.spec).name.removesuffix(".toml").removesuffix(".net.xml")
    driver = config.driver.name.replace(":", "_").replace(".", "_")
    base = Path("runs") / f"{net}-{driver}-seed{config.seed}"
    out, k = base, 1
    while out.exists():
        k += 1
        out = base.with_name(f"{base.name}-{k}")
    return out


def prepare_run_dir(config: StudyConfig, settings: RunSettings) -> Path:
    out = Path(settings.out) if settings.out else default_out(config)
    try:
        return _prepare(out, config, settings)
    except OSError as exc:
        raise MoodcrossError(f"{out}: cannot use as run directory: {exc.strerror or exc}") \
            from None


def _is_run_dir(path: Path) -> bool:
    return (path / "config.toml").exists() or (path / "manifest.json").exists()


def _prepare(out: Path, config: StudyConfig, settings: RunSettings) -> Path:
    existing = out.exists() and any(out.iterdir())
    if existing and settings.resume:
        recorded = out / "config.toml"
        if not recorded.exists():
            raise MoodcrossError(f"{out}: not a moodcross run directory (no config.toml)")
        before = parse_config(recorded.read_text(encoding="utf-8"), source=str(recorded))
        differences = diff_configs(before, config)
        if differences:
            raise MoodcrossError(f"{out}: cannot resume with a different configuration: "
                                 + "; ".join(differences))
        return out
    if existing and not settings.force:
        raise MoodcrossError(f"{out}: run directory exists; use --resume to continue it or "
                             "--force to replace it")
    if existing:
        if not _is_run_dir(out):  # --force replaces runs, never an unrelated folder
            raise MoodcrossError(f"{out}: exists and is not a moodcross run directory; "
                                 "refusing to replace it")
        shutil.rmtree(out)
    elif settings.resume:
        raise MoodcrossError(f"{out}: nothing to resume (no such run directory)")
    (out / "parts").mkdir(parents=True, exist_ok=True)
    (out / "config.toml").write_text(to_toml(config), encoding="utf-8")
    return out


def _versions() -> dict[str, str]:
    from importlib.metadata import PackageNotFoundError, version

    found = {}
    for name in ("moodcross", "eclipse-sumo", "libsumo", "torch", "numpy", "gymnasium"):
        try:
            found[name] = version(name)
        except PackageNotFoundError:
            found[name] = "not installed"
    found["python"] = platform.python_version()
    return found


def _read_manifest(run_dir: Path) -> dict:
    path = run_dir / "manifest.json"
    try:
        return json.loads(path.read_text(encoding="utf-8")) if path.exists() else {}
    except json.JSONDecodeError:
        return {}


def _write_manifest(run_dir: Path, **fields: object) -> None:
    """Update manifest.json (wall_s adds up over a run and its resumes)."""
    path = run_dir / "manifest.json"
    manifest = _read_manifest(run_dir)
    manifest.update(fields)
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(manifest, indent=2) + "\n", encoding="utf-8")
    os.replace(tmp, path)


# -- running the participants ----------------------------------------------------------------

def _run_processes(config: StudyConfig, pending: Sequence[int], run_dir: Path, workers: int,
                   advance: Callable[[int], None]) -> list[Failure]:
    # fork starts workers in milliseconds and this process holds no simulation or threads
    # yet; elsewhere spawn is the safe default.
    ctx = mp.get_context("fork" if sys.platform.startswith("linux") else "spawn")
    queue = ctx.SimpleQueue()
    failures: list[Failure] = []
    with ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=_init_worker,
                             initargs=(queue,)) as pool:
        futures: dict[Future, int] = {pool.submit(participant_job, config, p, str(run_dir)): p
                                      for p in pending}
        remaining = set(futures)
        while remaining:
            done, remaining = wait(remaining, timeout=0.2, return_when=FIRST_COMPLETED)
            while not queue.empty():
                advance(queue.get())
            for future in done:
                p = futures[future]
                try:
                    failure = future.result()
                except BrokenProcessPool:
                    failure = Failure(p, f"participant {p}: its worker process died")
                if failure is not None:
                    failures.append(failure)
        while not queue.empty():
            advance(queue.get())
    return failures


def _run_ray(config: StudyConfig, pending: Sequence[int], run_dir: Path, settings: RunSettings,
             advance: Callable[[int], None]) -> list[Failure]:
    try:
        import ray
    except ImportError:
        raise MoodcrossError("--backend ray needs Ray: pip install 'moodcross[ray]'") from None
    from moodcross.records import PartWriter

    started_here = not ray.is_initialized()
    if started_here:
        ray.init(address=settings.ray_address, include_dashboard=False,
                 num_cpus=None if settings.ray_address else settings.worker_count(),
                 log_to_driver=False, logging_level=logging.ERROR)
    task = ray.remote(num_cpus=1)(participant_rows)
    refs = {task.remote(config, p): p for p in pending}
    failures: list[Failure] = []
    try:
        remaining = list(refs)
        while remaining:
            ready, remaining = ray.wait(remaining, num_returns=1)
            p = refs[ready[0]]
            try:
                trials, decisions, checkpoint = ray.get(ready[0])
            except Exception as exc:  # a RayTaskError wraps the participant's own error
                cause = getattr(exc, "cause", None) or exc
                failures.append(Failure(p, str(cause).strip().splitlines()[-1]))
                continue
            for path in part_paths(run_dir, p)[:2]:
                path.unlink(missing_ok=True)
            writer = PartWriter(run_dir, p)
            by_trial: dict[int, list] = {}
            for row in decisions:
                by_trial.setdefault(row[1], []).append(row)
            for row in trials:
                writer.write_trial(row, by_trial.get(row[1], []))
            writer.close()
            target = checkpoint_path(run_dir, p)
            target.parent.mkdir(parents=True, exist_ok=True)
            target.write_bytes(checkpoint)
            mark_done(run_dir, p, len(trials), len(decisions))
            advance(len(trials))
    finally:
        if started_here:
            ray.shutdown()
    return failures


def run_study(config: StudyConfig, settings: RunSettings,
              progress: Callable[[int], None] | None = None) -> Path:
    """Run (or resume) the study; return the run directory with its final tables.

    `progress`, if given, replaces the run's own progress bar (a sweep's one bar over all its
    runs): it is called once with the trials already on disk, then with each finished one."""
    study_network(config)  # a bad network fails here, in one line, before any worker starts
    _validate_driver(config)
    run_dir = prepare_run_dir(config, settings)
    per_participant = config.blocks * config.trials_per_block
    pending = [p for p in range(config.participants)
               if not is_done(run_dir, p, per_participant)]
    started = time.time()
    before = _read_manifest(run_dir)
    _write_manifest(run_dir, seed=config.seed, participants=config.participants,
                    versions=_versions(), backend=settings.backend, status="running",
                    started=before.get("started", _stamp(started)),
                    workers=settings.worker_count())
    finished_before = sum(_counts(run_dir, p)[0] for p in pending)  # kept on resume
    total = config.participants * per_participant
    on_disk = total - len(pending) * per_participant + finished_before
    bar = _progress(total, on_disk, settings.quiet) if progress is None \
        else _Hook(progress, on_disk)
    try:
        if settings.backend == "ray":
            failures = _run_ray(config, pending, run_dir, settings, bar.update)
        else:
            workers = max(1, min(settings.worker_count(), len(pending) or 1))
            failures = _run_processes(config, pending, run_dir, workers, bar.update)
    finally:
        bar.close()
    ended = time.time()
    if failures:
        _write_manifest(run_dir, status="failed", ended=_stamp(ended),
                        wall_s=round(before.get("wall_s", 0.0) + ended - started, 3))
        for f in failures:
            if f.detail:
                print(f.detail, file=sys.stderr)
        names = ", ".join(str(f.participant) for f in sorted(failures, key=lambda f: f.participant))
        first = min(failures, key=lambda f: f.participant).message
        raise MoodcrossError(
            f"{len(failures)} participant(s) failed ({names}); first: {first}. The other "
            f"participants' results are kept: fix the cause, then `moodcross run --out "
            f"{run_dir} --resume`")
    merge_parts(run_dir, config.participants)
    _write_manifest(run_dir, status="finished", ended=_stamp(ended),
                    wall_s=round(before.get("wall_s", 0.0) + ended - started, 3))
    return run_dir


def _validate_driver(config: StudyConfig) -> None:
    import numpy as np

    from drivers.registry import make_driver

    make_driver(config.driver.name, dict(config.driver.params), np.random.default_rng(0))


def _stamp(t: float) -> str:
    return datetime.fromtimestamp(t, tz=UTC).isoformat(timespec="seconds")


class _NoBar:
    def update(self, n: int = 1) -> None:
        pass

    def close(self) -> None:
        pass


class _Hook:
    def __init__(self, advance: Callable[[int], None], initial: int) -> None:
        self.update = advance
        advance(initial)

    def close(self) -> None:
        pass


def _progress(total: int, initial: int, quiet: bool):
    if quiet:
        return _NoBar()
    from tqdm import tqdm

    return tqdm(total=total, initial=initial, unit="trial", desc="trials", dynamic_ncols=True,
                smoothing=0.1)


# -- the command line ------------------------------------------------------------------------

def settings_from_cli(args) -> tuple[StudyConfig, RunSettings]:
    """The configuration the flags ask for: the --config file (or, resuming without one,
    the run directory's recorded config.toml; else the defaults) with the flags on top."""
    recorded = Path(args.out) / "config.toml" if args.out else None
    if args.config:
        config = load_config(args.config)
    elif args.resume and recorded is not None and recorded.is_file():
        config = load_config(recorded)
    else:
        config = StudyConfig()
    params: dict[str, str] = {}
    for item in args.driver_param:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise ConfigError(f"--driver-param must be KEY=VALUE (got {item!r})")
        value = value.strip()
        # a relative file (e.g. a replay CSV) means the same file from any working directory
        params[key.strip()] = str(Path(value).resolve()) if Path(value).is_file() else value
    net = args.net
    if net is not None and Path(net).exists():
        net = str(Path(net).resolve())
    config = apply_overrides(config, participants=args.participants, seed=args.seed,
                             network_spec=net,
                             network_av_route=tuple(args.av_route) if args.av_route else None,
                             network_human_route=tuple(args.human_route)
                             if args.human_route else None, driver_name=args.driver,
                             driver_params=params or None)
    settings = RunSettings(workers=args.workers if args.workers is not None else 0,
                           backend=args.backend or "process", ray_address=args.ray_address,
                           out=Path(args.out) if args.out else None, resume=args.resume,
                           force=args.force, quiet=args.quiet)
    return config, settings


def run_from_cli(args) -> int:
    config, settings = settings_from_cli(args)
    run_dir = run_study(config, settings)
    if not settings.quiet:
        import pandas as pd

        from moodcross.analysis.study import summary_table

        print(f"\nrun directory: {run_dir}")
        print(summary_table(pd.read_csv(run_dir / "trials.csv")))
    if not args.no_report:
        from moodcross.analysis.report import write_report

        report = write_report(run_dir)
        if not settings.quiet:
            print(f"report: {report / 'report.md'}")
    return 0
