"""Curation: deduplication, data cards, and the FiftyOne view with its tag round trip."""
