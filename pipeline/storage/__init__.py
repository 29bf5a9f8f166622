"""Dataset storage: Parquet tables as directories of atomically written part files.

:mod:`pipeline.storage.schema` defines the tables, columns and metadata keys;
:mod:`pipeline.storage.parquet` writes (:class:`DatasetWriter`) and reads them.
"""
from pipeline.storage.parquet import (
    DatasetWriter,
    Manifest,
    StoredDataset,
    completeness_warning,
    read_dataset,
    read_manifest,
    read_provenance,
    read_table,
    stored_urdfs,
)
from pipeline.storage.schema import SCHEMA_VERSION, TABLES

__all__ = ["SCHEMA_VERSION", "TABLES", "DatasetWriter", "Manifest", "StoredDataset",
           "completeness_warning", "read_dataset", "read_manifest", "read_provenance", "read_table",
           "stored_urdfs"]
