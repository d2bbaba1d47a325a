"""Core types used by every stage: boxes, samples, manifests, findings, atomic I/O and schema checks."""
from dsops.core.errors import DsopsError, UsageError, DataError
from dsops.core.types import Box, Sample, Source
from dsops.core.manifest import Manifest
from dsops.core.findings import Finding, Severity

__all__ = ["Box", "Sample", "Source", "Manifest", "Finding", "Severity", "DsopsError", "UsageError", "DataError"]
