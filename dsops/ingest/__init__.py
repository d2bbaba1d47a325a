"""Ingest and validation: annotation sources -> manifest + a report in which nothing is lost silently.

    from dsops.ingest import SourceSpec, ingest
    manifest, report = ingest([SourceSpec("data/normalized-labels", "yolo", "generalization",
                                          images="data/images", classes="data/drone.names")], name="dronenet")
"""
from dsops.core.codes import CODES
from dsops.ingest.classmap import ClassMap
from dsops.ingest.ingest import IngestConfig, SourceSpec, ingest, run
from dsops.ingest.report import Report
from dsops.ingest.validate import validate

__all__ = ["ClassMap", "CODES", "IngestConfig", "SourceSpec", "ingest", "run", "Report", "validate"]
