"""Dataset storage: Parquet tables as directories of atomically written part files."""
from pipeline.storage.parquet import (
    SCHEMA_VERSION,
    TABLES,
    Dataset,
    Manifest,
    read_provenance,
    read_table,
)

__all__ = ["SCHEMA_VERSION", "TABLES", "Dataset", "Manifest", "read_provenance", "read_table"]
