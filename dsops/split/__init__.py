"""Subsets, stratified group-aware deterministic train / val / test splits, and the leakage audit."""
from dsops.split.audit import audit
from dsops.split.config import SplitConfig, SubsetTarget, NearDuplicateConfig, load_split_config
from dsops.split.splitter import SplitReport, collect_links, split_manifest

__all__ = ["SplitConfig", "SubsetTarget", "NearDuplicateConfig", "load_split_config", "SplitReport",
           "split_manifest", "collect_links", "audit"]
