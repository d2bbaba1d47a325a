"""FiftyOne's embedded database: the mongod dsops finds, the folder it serves, no network at import."""
from __future__ import annotations

import json
import os
import subprocess
import sys
from importlib import metadata
from pathlib import Path

import pytest

from dsops.curate import fiftyone_db

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def db():
    info = fiftyone_db.connect()
    yield info


def test_mongod_is_the_ubuntu2204_wheels_binary_and_runs_here():
    mongod = fiftyone_db.find_mongod()
    shipped = [Path(f.locate()).resolve() for f in metadata.files(fiftyone_db.DB_PACKAGE) if f.name == "mongod"]
    assert mongod in shipped
    assert fiftyone_db.mongod_version(mongod).startswith("v6.")


def test_explicit_mongod_that_does_not_exist_is_skipped_for_the_shipped_one(monkeypatch, tmp_path):
    monkeypatch.setenv(fiftyone_db.ENV_MONGOD, str(tmp_path / "nope" / "mongod"))
    assert fiftyone_db.find_mongod().name == "mongod"


def test_db_dir_precedence(monkeypatch, tmp_path):
    monkeypatch.setenv("FIFTYONE_DATABASE_DIR", str(tmp_path / "fo"))
    monkeypatch.delenv(fiftyone_db.ENV_DB_DIR, raising=False)
    assert fiftyone_db.resolve_db_dir() == tmp_path / "fo"
    monkeypatch.setenv(fiftyone_db.ENV_DB_DIR, str(tmp_path / "ds"))
    assert fiftyone_db.resolve_db_dir() == tmp_path / "ds"
    assert fiftyone_db.resolve_db_dir(tmp_path / "arg") == tmp_path / "arg"
    monkeypatch.delenv(fiftyone_db.ENV_DB_DIR)
    monkeypatch.delenv("FIFTYONE_DATABASE_DIR")
    assert fiftyone_db.resolve_db_dir() == Path.cwd() / ".dsops" / "fiftyone-db"


def test_embedded_mongod_serves_the_managed_folder(db):
    import fiftyone as fo
    import fiftyone.core.odm.database as fod

    assert db.mongod == str(fiftyone_db.find_mongod()) and db.database_uri is None
    opts = fod.get_db_client().admin.command("getCmdLineOpts")
    assert Path(opts["parsed"]["storage"]["dbPath"]).resolve() == Path(db.database_dir)
    assert Path(db.database_dir) == fiftyone_db.resolve_db_dir()
    assert (Path(db.database_dir) / "WiredTiger").is_file()
    assert fo.config.do_not_track is True
    assert [p for _, p in fiftyone_db.running_db_services()] == [db.database_dir]
    print(f"database started/attached in {db.start_seconds:.2f} s ({db.mongod_version})")


def test_fresh_process_imports_offline_and_refuses_a_database_for_another_folder(db, tmp_path):
    """One fresh interpreter (importing FiftyOne is the slow part): ``import fiftyone`` opens no socket and leaves
    tracking off; then, with this session's database running, connecting for another folder is refused, because
    FiftyOne itself would attach to the running one whatever the folder."""
    code = (
        "import json, sys\n"
        "events = []\n"
        "sys.addaudithook(lambda ev, args: events.append(ev) if ev in ('socket.connect', 'socket.getaddrinfo') "
        "else None)\n"
        "from dsops.curate import fiftyone_db\n"
        "from dsops.core.errors import DataError\n"
        "fiftyone_db.telemetry_off()\n"
        "import fiftyone as fo\n"
        "doc = {'events': events, 'dnt': fo.config.do_not_track}\n"
        "try:\n    fiftyone_db.connect(sys.argv[1])\nexcept DataError as e:\n    doc['refused'] = str(e)\n"
        "print(json.dumps(doc))\n")
    env = {k: v for k, v in os.environ.items() if k not in ("FIFTYONE_DO_NOT_TRACK", "FIFTYONE_PRIVATE_DATABASE_PORT")}
    out = subprocess.run([sys.executable, "-c", code, str(tmp_path / "other")], capture_output=True, text=True,
                         timeout=180, cwd=ROOT, env=env)
    assert out.returncode == 0, out.stderr
    doc = json.loads(out.stdout.strip().splitlines()[-1])
    assert doc["events"] == [] and doc["dnt"] is True
    assert "another folder is running" in doc["refused"] and db.database_dir in doc["refused"]
    assert not (tmp_path / "other").exists()
