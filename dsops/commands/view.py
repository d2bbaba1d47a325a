"""`dsops view`: build or refresh the FiftyOne dataset of a manifest and open the App on localhost."""
from __future__ import annotations

import sys
from pathlib import Path
from urllib.parse import quote

from dsops.commands._common import add_json_flag, emit
from dsops.core.errors import UsageError

NAME = "view"
HELP = "build/refresh the FiftyOne dataset of a manifest (+ predictions, TP/FP/FN) and open the App"
DESCRIPTION = """\
Build or refresh a persistent FiftyOne dataset from MANIFEST: images, ground truth, subset/split/group fields,
validation findings as `issue:<code>` tags. A refresh updates it in place (samples matched by key); tags set in
the App survive it. Then launch the App on localhost until Ctrl+C (`--no-app`: only build).

The database is FiftyOne's embedded MongoDB in --db-dir (default $DSOPS_FIFTYONE_DB_DIR, else ./.dsops/fiftyone-db).

examples:
  dsops view data/manifest.jsonl --report data/report.json
  dsops view data/manifest.jsonl --predictions runs/adg-s --no-app --json
Tag samples `exclude` / `relabel` in the App, then: dsops tags pull MANIFEST -o NEW_MANIFEST
A manifest re-ingested after `dsops prelabel` opens on the saved view `prelabel-review`: the pre-labelled images
nobody reviewed, least certain first (lowest model score; an image without a box first of all), each box with its
source (human / model / model-edited) and the model's score as confidence.
"""


def add_arguments(p) -> None:
    p.add_argument("manifest", type=Path, help="manifest .jsonl written by dsops")
    p.add_argument("--dataset", help="FiftyOne dataset name (default: the manifest's name)")
    p.add_argument("--db-dir", help="FiftyOne database folder (default: $DSOPS_FIFTYONE_DB_DIR or ./.dsops/fiftyone-db)")
    p.add_argument("--report", type=Path, help="validation report JSON (its findings become issue:<code> tags)")
    p.add_argument("--predictions", type=Path, action="append", default=[], metavar="RUN",
                   help="run folder holding predictions.jsonl (or the file); adds pred_<run> and eval_<run> "
                        "TP/FP/FN fields; repeatable")
    p.add_argument("--iou", type=float, default=0.5, help="IoU for TP/FP/FN matching (default 0.5)")
    p.add_argument("--no-app", action="store_true", help="build the dataset only; do not launch the App")
    p.add_argument("--port", type=int, default=5151, help="App port on localhost (default 5151)")
    p.add_argument("--address", default="127.0.0.1", help="App address (default 127.0.0.1: this machine only)")
    add_json_flag(p)


def read_findings(path: Path) -> list[dict]:
    """The findings of a validation report (`dsops ingest` / `dsops validate`, schemas/validation-report)."""
    from dsops.curate.jsonfile import read_json

    return read_json(path, "validation-report", missing_fix="pass the report `dsops ingest` wrote")["findings"]


def run(args) -> int:
    from dsops.core.manifest import Manifest
    from dsops.curate import fiftyone_db
    from dsops.curate.fiftyone_view import REVIEW_VIEW, add_predictions, build_dataset, save_review_view
    from dsops.curate.predictions import read_predictions, predictions_path

    manifest = Manifest.read(args.manifest)
    if not args.no_app:
        _check_port_free(args.address, args.port)  # before minutes of building, not after
    findings = read_findings(args.report) if args.report else []
    runs = [(p, read_predictions(p)) for p in args.predictions]  # check every file before touching the database
    built = build_dataset(manifest, name=args.dataset, findings=findings, db_dir=args.db_dir)
    evaluated = [add_predictions(built.dataset, preds, run_name=_run_name(p, predictions_path(p)), iou=args.iou,
                                 db_dir=args.db_dir) for p, preds in runs]
    to_review = save_review_view(built.dataset)
    lines = [f"dataset {built.dataset!r}: {built.num_samples} samples (+{built.added} ~{built.updated} "
             f"-{built.removed} ={built.unchanged}) in {built.seconds:.1f} s; database {built.db['database_dir']} "
             f"(started in {built.db['start_seconds']:.1f} s)"]
    if built.missing_images:
        lines.append(f"  note: {built.missing_images} image files are missing (the App shows them broken); "
                     f"the manifest's source roots: {', '.join(s.root for s in manifest.sources)}")
    for e in evaluated:
        mAP = f", mAP@[.5:.95] {e.map50_95:.3f}" if e.map50_95 >= 0 else ""
        lines.append(f"  {e.pred_field}: {e.num_samples} samples, TP {e.tp} FP {e.fp} FN {e.fn}{mAP} "
                     f"(fields {e.eval_key}_tp/_fp/_fn)")
        if not e.same_manifest:
            lines.append(f"  note: {e.pred_field} was predicted on another manifest version than "
                         f"{manifest.version}; ground truth may have changed since")
    if to_review:
        lines.append(f"  {to_review} pre-labelled images nobody reviewed, least certain first: saved view "
                     f"{REVIEW_VIEW!r} (the App opens on it; boxes carry source and confidence)")
    doc = {"dataset": built.to_dict(), "predictions": [e.to_dict() for e in evaluated], "app": None,
           "review": {"view": REVIEW_VIEW if to_review else None, "unreviewed_images": to_review}}
    if args.no_app:
        emit(args, doc, "\n".join(lines))
        return 0
    if not args.json:
        print("\n".join(lines), flush=True)
    import fiftyone as fo

    ds = fo.load_dataset(built.dataset)
    session = fo.launch_app(ds, view=ds.load_saved_view(REVIEW_VIEW) if to_review else None, port=args.port,
                            address=args.address, remote=True, auto=False)
    host = "localhost" if args.address in ("127.0.0.1", "localhost") else args.address
    url = f"http://{host}:{args.port}/datasets/{quote(built.dataset)}" + (f"?view={REVIEW_VIEW}" if to_review else "")
    doc["app"] = {"url": url, "port": args.port, "address": args.address}
    # the last line (or the JSON document) means "the App answers now"; scripts and tests wait for it
    emit(args, doc, f"App: {url}  (Ctrl+C to stop)")
    sys.stdout.flush()
    _stop_on_signals()
    try:
        session.wait(-1)
    except KeyboardInterrupt:
        pass  # Ctrl+C is how the user ends `dsops view`
    finally:
        shutdown(session)
    return 0


SHUTDOWN_S = 5.0


def _stop_on_signals() -> None:
    """Ctrl+C (SIGINT) and a service manager's SIGTERM end the App. Set here, not left to Python: a shell that
    starts a job in the background (`cmd &`, nohup, CI runners) hands it SIGINT ignored, and Python then never
    raises KeyboardInterrupt, so `dsops view` (and the test that stops it so) waited forever."""
    import signal

    def interrupt(signum, frame):
        raise KeyboardInterrupt

    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, interrupt)


def shutdown(session, seconds: float = SHUTDOWN_S) -> None:
    """Stop the App server and release the database, giving up after ``seconds``.

    FiftyOne waits for its service processes without a limit, and they stop mongod, which on a loaded machine took
    over a minute. Each service is told to stop by the close of its stdin, which also happens when this process
    exits, so past the limit dsops exits at once and lets them finish on their own."""
    import os
    import threading

    from dsops.curate import fiftyone_db

    def stop():
        session.close()
        fiftyone_db.disconnect()

    def leave() -> None:
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(0)  # not sys.exit: FiftyOne's exit handlers would wait for the same services again

    worker = threading.Thread(target=stop, name="dsops-view-shutdown", daemon=True)
    worker.start()
    worker.join(seconds)
    if worker.is_alive():
        print(f"dsops view: the App server and database are still stopping after {seconds:.0f} s; they finish "
              "in the background", file=sys.stderr, flush=True)
        leave()
    # Stopped in time, but the interpreter's exit still joins FiftyOne's non-daemon threads and runs its exit
    # handlers, which wait without a limit too (a full test suite's load made `dsops view` hang there past 30 s):
    # past the same limit again, exit anyway.
    watchdog = threading.Timer(seconds, leave)
    watchdog.daemon = True
    watchdog.start()


def _check_port_free(address: str, port: int) -> None:
    """FiftyOne would reuse any App server already on the port (perhaps serving another database) or time out."""
    import socket

    with socket.socket() as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind((address, port))
        except OSError as e:
            raise UsageError(f"cannot serve the App on {address}:{port}: {e.strerror}",
                             fix="pass --port with a free port, or stop what uses it (another `dsops view`?)") from None


def _run_name(arg: Path, file: Path) -> str:
    return (arg if arg.is_dir() else file.parent).resolve().name
