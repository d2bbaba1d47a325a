"""Run a loaded pipeline: skip unchanged stages, run the rest in staging, move outputs into place, lock.

The semantics of ``dvc repro``: a stage runs when its params, code, inputs or outputs differ from its lock entry
(or it is forced); its outputs are written to WORKDIR/.staging/<stage>/ and moved over the old ones only when
``run`` returned and wrote all of them; the lock entry is written atomically right after. A failing stage stops
the run, leaves no partial output and keeps every earlier output and lock entry.

A RESUMABLE stage kind (train) is the exception, like DVC's ``persist: true`` outputs: the lock's ``interrupted``
section records its attempt (params, code, inputs) when it starts and each checkpoint it reports, and its staging
folder is kept when it stops after a checkpoint (Ctrl+C, a failure, or a kill -9 / reboot / OOM kill, which no
``finally`` sees). The next run hands the kept outputs back (``context.resume``) when params, code and inputs are
those of the attempt; otherwise, or with --force, it starts afresh and says why.
"""
from __future__ import annotations

import contextlib
import copy
import datetime as dt
import difflib
import errno
import json
import logging
import os
import shutil
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path

from dsops import __version__
from dsops.core.errors import DataError, DsopsError, UsageError
from dsops.pipeline.context import Progress, StageContext
from dsops.pipeline.hashing import HashCache
from dsops.pipeline.lock import read_lock, write_lock
from dsops.pipeline.plan import artifact, fingerprint_changes, reasons_to_run, static_fingerprint
from dsops.pipeline.spec import Pipeline, Stage

log = logging.getLogger("dsops.pipeline")

# Stage statuses in results and `dsops run --json`.
RAN, SKIPPED, FAILED, WOULD_RUN, WOULD_SKIP, NOT_REACHED, EXCLUDED = (
    "ran", "skipped", "failed", "would-run", "would-skip", "not-reached", "excluded")


@dataclass
class StageResult:
    name: str
    kind: str
    status: str
    reasons: list[str] = field(default_factory=list)
    duration_s: float | None = None
    summary: dict | None = None
    error: str | None = None

    def to_dict(self) -> dict:
        return {k: v for k, v in self.__dict__.items() if v is not None}


@dataclass
class RunResult:
    pipeline: Path
    workdir: Path
    lock: Path
    log: Path | None
    dry_run: bool
    stages: list[StageResult] = field(default_factory=list)
    duration_s: float = 0.0

    @property
    def ok(self) -> bool:
        return not any(s.status == FAILED for s in self.stages)

    @property
    def status(self) -> str:
        return "failed" if not self.ok else "dry-run" if self.dry_run else "ok"

    def to_dict(self) -> dict:
        return {"kind": "dsops.run", "status": self.status, "pipeline": str(self.pipeline),
                "workdir": str(self.workdir), "lock": str(self.lock), "log": str(self.log) if self.log else None,
                "duration_s": round(self.duration_s, 3), "stages": [s.to_dict() for s in self.stages]}


def run_pipeline(pipeline: Pipeline, *, force: tuple[str, ...] = (), until: str | None = None,
                 dry_run: bool = False, show_progress: bool = False) -> RunResult:
    for name in (*force, *([until] if until else [])):
        if name not in pipeline.stages:
            near = difflib.get_close_matches(name, pipeline.stages, n=1)
            raise UsageError(f"no stage {name!r} in the pipeline", file=str(pipeline.file),
                             fix=(f"did you mean {near[0]!r}? " if near else "") +
                             f"stages: {', '.join(pipeline.stages)}")
    selected = set(pipeline.with_upstream(until) if until else pipeline.stages)
    t0 = time.perf_counter()
    result = RunResult(pipeline.file, pipeline.workdir, pipeline.lock_path, None, dry_run)
    lock = read_lock(pipeline.lock_path, pipeline.name, pipeline.file)
    if lock["pipeline"] != str(pipeline.file):
        # Records are compared by content, so they still hold; but two files sharing one workdir is usually a slip.
        log.warning("%s was written for %s, now used by %s (do two pipelines share this workdir?)",
                    pipeline.lock_path, lock["pipeline"], pipeline.file)
        lock["pipeline"] = str(pipeline.file)
    with contextlib.ExitStack() as stack:
        if not dry_run:
            stack.enter_context(_workdir_guard(pipeline.guard_path))
            result.log = stack.enter_context(_run_log(pipeline.log_dir))
        cache = HashCache(None if dry_run else pipeline.hash_cache_path)
        log.info("pipeline %s (%s), workdir %s", pipeline.name, pipeline.file, pipeline.workdir)
        pending: set[str] = set()   # stages that ran or would run in this invocation
        failed = False
        for stage in pipeline.stages.values():
            if failed:
                result.stages.append(StageResult(stage.name, stage.kind.kind, NOT_REACHED))
                continue
            if stage.name not in selected:
                result.stages.append(StageResult(stage.name, stage.kind.kind, EXCLUDED,
                                                 [f"not needed by --until {until}"]))
                continue
            res = _visit(pipeline, stage, lock, cache, force, dry_run, pending, show_progress)
            result.stages.append(res)
            failed = res.status == FAILED
        if not dry_run:
            cache.save()
    result.duration_s = time.perf_counter() - t0
    log.info("run %s in %.1f s", result.status, result.duration_s)
    return result


def _visit(pipeline: Pipeline, stage: Stage, lock: dict, cache: HashCache, force, dry_run: bool,
           pending: set[str], show_progress: bool) -> StageResult:
    fp = static_fingerprint(stage)
    # In a dry run an upstream stage that would run has not written its outputs: this stage's inputs are unknown.
    waiting = [u for u in stage.upstream if u in pending] if dry_run else []
    try:
        inputs = None if waiting else {k: _input_artifact(pipeline, stage, k, cache) for k in stage.inputs}
    except DataError as e:
        log.error("%s: failed: %s", stage.name, e)
        return StageResult(stage.name, stage.kind.kind, FAILED, ["inputs missing"], error=str(e))
    reasons = (["forced (--force)"] if stage.name in force else []) + \
        [f"upstream {u} would run" for u in waiting] + \
        reasons_to_run(stage, lock["stages"].get(stage.name), fp, inputs, pipeline.workdir, cache)
    if not reasons:
        why = ["unchanged", *_kept_aside(pipeline, stage, lock)]
        log.info("%s: skip: %s", stage.name, "; ".join(why))
        return StageResult(stage.name, stage.kind.kind, WOULD_SKIP if dry_run else SKIPPED, why)
    pending.add(stage.name)
    resume, why = _kept_partial(pipeline, stage, lock, fp, inputs, forced=stage.name in force, dry_run=dry_run)
    reasons += why
    if dry_run:
        log.info("%s: would run: %s", stage.name, "; ".join(reasons))
        return StageResult(stage.name, stage.kind.kind, WOULD_RUN, reasons)
    log.info("%s: run: %s", stage.name, "; ".join(reasons))
    try:
        entry = _execute(pipeline, stage, fp, inputs, cache, show_progress, lock, resume)
    except Exception as e:  # the stage failed: its error (a bug's with traceback) is the run's result
        expected = isinstance(e, DsopsError)
        log.error("%s: failed: %s", stage.name, e, exc_info=not expected)
        text = str(e) if expected else "".join(traceback.format_exception(e)).rstrip()
        return StageResult(stage.name, stage.kind.kind, FAILED, reasons, error=text)
    lock["stages"][stage.name] = entry
    lock.get("interrupted", {}).pop(stage.name, None)
    write_lock(pipeline.lock_path, lock, list(pipeline.stages))
    log.info("%s: done in %.1f s: %s", stage.name, entry["duration_s"], _short_summary(entry["summary"]))
    return StageResult(stage.name, stage.kind.kind, RAN, reasons, entry["duration_s"], entry["summary"])


def _input_artifact(pipeline: Pipeline, stage: Stage, name: str, cache: HashCache) -> dict:
    inp = stage.inputs[name]
    if not inp.path.exists():
        how = f"output {inp.producer[0]}.{inp.producer[1]} was never written" if inp.producer else "it does not exist"
        raise DataError(f"stages.{stage.name}.inputs.{name}: {inp.path}: {how}", file=str(pipeline.file),
                        fix=f"run the stage {inp.producer[0]} first" if inp.producer else "check the path")
    return artifact(inp.path, pipeline.workdir, cache)


def _kept_partial(pipeline: Pipeline, stage: Stage, lock: dict, fp: dict, inputs: dict | None, forced: bool,
                  dry_run: bool) -> tuple[Progress | None, list[str]]:
    """Whether the stage resumes what its interrupted attempt left in staging, and the reason that says so."""
    attempt = lock.get("interrupted", {}).get(stage.name)
    if attempt is None:
        return None, []
    progress = Progress.from_dict(attempt["progress"]) if attempt["progress"] else None
    state = _attempt_state(attempt, dry_run)
    head = f"{state} after {progress}" if progress else state
    if forced:
        changes = ["--force starts afresh"]
    elif progress is None:
        changes = ["no checkpoint to resume from"]
    elif not stage.kind.resumable:
        changes = [f"stage kind {stage.kind.kind!r} no longer resumes"]
    elif not (pipeline.staging_dir / stage.name / "new").is_dir():
        changes = [f"its kept outputs in {pipeline.staging_dir / stage.name} are gone"]
    else:
        changes = fingerprint_changes(attempt, fp, inputs)
    if changes:
        return None, [f"{head}; starts afresh: {'; '.join(changes)}"]
    # stopped after its last checkpoint (train: in the final validation or plots): what is left is the finish
    where = (f"finishes after its last {progress.unit}" if progress.done >= progress.total
             else f"resumes at {progress.unit} {progress.done + 1}")
    if inputs is None:  # a dry run whose upstream stages would run first: their outputs decide
        return progress, [f"{head}: {where} if its inputs stay the same"]
    return progress, [f"{head}: {where}"]


def _kept_aside(pipeline: Pipeline, stage: Stage, lock: dict) -> list[str]:
    """An unchanged stage whose lock still holds an interrupted attempt (one of other params, code or inputs, e.g.
    params changed, Ctrl+C, then changed back): its kept outputs stay, since they may be hours of epochs, and the
    reason says where they are and how to drop them."""
    attempt = lock.get("interrupted", {}).get(stage.name)
    if attempt is None:
        return []
    progress = f" after {Progress.from_dict(attempt['progress'])}" if attempt["progress"] else ""
    return [f"an interrupted attempt{progress} with other params, code or inputs stays kept in "
            f"{pipeline.staging_dir / stage.name} (resumed if they come back; --force {stage.name} drops it)"]


def _attempt_state(attempt: dict, dry_run: bool) -> str:
    if attempt["status"] != "running":
        return {"interrupted": "interrupted (Ctrl+C)", "failed": "failed"}[attempt["status"]]
    # "running" is only ever left behind by a process that died without unwinding (kill -9, OOM killer, reboot):
    # the workdir guard keeps a second run out while the first lives. A dry run takes no guard and may look at a
    # live one (a run that holds the guard knows the pid is dead, even if the system gave it to another process).
    pid = attempt["pid"]
    return f"running now (pid {pid})" if dry_run and _alive(pid) else f"interrupted (pid {pid} killed)"


def _execute(pipeline: Pipeline, stage: Stage, fp: dict, inputs: dict, cache: HashCache, show_progress: bool,
             lock: dict, resume: Progress | None) -> dict:
    staging = pipeline.staging_dir / stage.name
    if resume is None:
        _remove(staging)  # leftovers of a run that was killed, or kept outputs that no longer apply
    staged = {k: staging / "new" / k / final.name for k, final in stage.outputs.items()}
    for p in staged.values():
        p.parent.mkdir(parents=True, exist_ok=True)
    started = _now()
    attempt = None
    if stage.kind.resumable:
        attempt = {**fp, "inputs": inputs, "started": started, "pid": os.getpid(), "status": "running",
                   "progress": resume.to_dict() if resume else None}
        lock.setdefault("interrupted", {})[stage.name] = attempt
        write_lock(pipeline.lock_path, lock, list(pipeline.stages))

    def on_checkpoint(progress: Progress) -> None:
        attempt["progress"] = progress.to_dict()
        write_lock(pipeline.lock_path, lock, list(pipeline.stages))

    keep = False
    t0 = time.perf_counter()
    try:
        kwargs = {}
        if stage.kind.wants_context:
            kwargs["context"] = StageContext(stage.name, pipeline.workdir, dict(stage.outputs), show_progress,
                                             logging.getLogger(f"dsops.stage.{stage.name}"), resume,
                                             on_checkpoint if attempt is not None else None)
        summary = stage.kind.run(copy.deepcopy(stage.params), {k: i.path for k, i in stage.inputs.items()},
                                 dict(staged), **kwargs)
        summary = _check_summary(stage, summary)
        missing = [k for k, p in staged.items() if not p.exists()]
        if missing:
            raise DataError(f"stage {stage.name!r} returned without writing output(s) {', '.join(missing)}",
                            file=stage.kind.module.__file__, fix="write every declared output, or raise an error")
        _move_into_place(staged, stage.outputs, staging / "old")
    except BaseException as e:  # KeyboardInterrupt too: Ctrl+C must keep a checkpointed attempt
        if attempt is not None:
            keep = attempt["progress"] is not None
            if keep:
                attempt["status"] = "interrupted" if isinstance(e, KeyboardInterrupt) else "failed"
                log.warning("%s: %s after %s; its outputs are kept in %s and the next run resumes them "
                            "(--force %s starts afresh)", stage.name, attempt["status"],
                            Progress.from_dict(attempt["progress"]), staging, stage.name)
            else:
                del lock["interrupted"][stage.name]
            write_lock(pipeline.lock_path, lock, list(pipeline.stages))
        raise
    finally:
        if not keep:
            _remove(staging)
        with contextlib.suppress(OSError):
            pipeline.staging_dir.rmdir()  # only when empty
    duration = time.perf_counter() - t0
    outputs = {k: artifact(p, pipeline.workdir, cache) for k, p in stage.outputs.items()}
    return {**fp, "inputs": inputs, "outputs": outputs, "started": started, "finished": _now(),
            "duration_s": round(duration, 3), "dsops_version": __version__, "summary": summary,
            **({"resumed_from": resume.to_dict()} if resume else {})}


def _check_summary(stage: Stage, summary) -> dict:
    if summary is None:
        return {}
    if not isinstance(summary, dict):
        raise DsopsError(f"stage {stage.name!r} returned {type(summary).__name__}, not a dict summary",
                         file=stage.kind.module.__file__)
    try:
        return json.loads(json.dumps(summary))
    except (TypeError, ValueError) as e:
        raise DsopsError(f"stage {stage.name!r} returned a summary that is not JSON: {e}",
                         file=stage.kind.module.__file__,
                         fix="return plain numbers, strings, lists and dicts") from None


def _move_into_place(staged: dict[str, Path], final: dict[str, Path], trash: Path) -> None:
    """Old outputs go to ``trash`` first, so a file can replace a folder and vice versa."""
    trash.mkdir(parents=True, exist_ok=True)
    for k, src in staged.items():
        dst = final[k]
        dst.parent.mkdir(parents=True, exist_ok=True)
        if dst.exists() or dst.is_symlink():
            _rename(dst, trash / k)
        _rename(src, dst)


def _rename(src: Path, dst: Path) -> None:
    try:
        os.replace(src, dst)
    except OSError as e:
        if e.errno != errno.EXDEV:
            raise
        shutil.move(str(src), str(dst))  # the output lives on another filesystem than the workdir


def _remove(path: Path) -> None:
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path)
    elif path.exists() or path.is_symlink():
        path.unlink()


def _now() -> str:
    return dt.datetime.now(dt.timezone.utc).isoformat(timespec="seconds")


def _short_summary(summary: dict, width: int = 160) -> str:
    text = ", ".join(f"{k}={json.dumps(v)}" for k, v in summary.items() if not isinstance(v, (dict, list)))
    return (text[: width - 3] + "...") if len(text) > width else text or "(no summary)"


@contextlib.contextmanager
def _run_log(log_dir: Path):
    """A log file per run with everything logged under "dsops" (runner and stage libraries)."""
    log_dir.mkdir(parents=True, exist_ok=True)
    stamp = dt.datetime.now(dt.timezone.utc).strftime("%Y%m%dT%H%M%S")
    path = log_dir / f"run-{stamp}.log"
    n = 1
    while path.exists():
        n += 1
        path = log_dir / f"run-{stamp}-{n}.log"
    handler = logging.FileHandler(path, encoding="utf-8")
    handler.setFormatter(logging.Formatter("%(asctime)s %(levelname)s %(name)s: %(message)s"))
    handler.setLevel(logging.DEBUG)
    root = logging.getLogger("dsops")
    old_level = root.level
    root.addHandler(handler)
    root.setLevel(logging.DEBUG)
    try:
        yield path
    finally:
        root.removeHandler(handler)
        root.setLevel(old_level)
        handler.close()


@contextlib.contextmanager
def _workdir_guard(marker: Path):
    """One `dsops run` per workdir at a time: two would move outputs under each other."""
    marker.parent.mkdir(parents=True, exist_ok=True)
    try:
        fd = os.open(marker, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
    except FileExistsError:
        pid = marker.read_text().strip() or "?"
        if pid.isdigit() and _alive(int(pid)):
            raise UsageError(f"another dsops run (pid {pid}) is using this workdir", file=str(marker.parent),
                             fix="wait for it to finish, or pass another --workdir") from None
        marker.unlink()  # left by a run that was killed
        fd = os.open(marker, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
    with os.fdopen(fd, "w") as f:
        f.write(str(os.getpid()))
    try:
        yield
    finally:
        marker.unlink(missing_ok=True)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True
