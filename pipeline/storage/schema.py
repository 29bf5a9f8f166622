"""The dataset schema: its tables, their columns and Arrow types, the manifest's name and
format, and the key-value metadata keys of every part file.

This is the one place that knows the schema: the writer (:mod:`pipeline.storage.parquet`), the
reader (:func:`pipeline.storage.read_dataset`) and the tests import it from here. It imports
nothing heavier than pyarrow.
"""
from __future__ import annotations

import re

import pyarrow as pa

#: a dataset's name (the config's ``name``): it names the directories data/<name>/ and
#: reports/<name>/, so one path component of letters, digits, '-' and '_'
DATASET_NAME_RE = re.compile(r"^[A-Za-z0-9_-]+$")

#: version of the layout, columns and metadata below (hashed into the config hash, so a dataset
#: of another schema version is refused on resume; case ids do not depend on it). "2": the
#: config is kept once, in :data:`PROVENANCE`, instead of in every part; the manifest records
#: every written part (:data:`PART_RECORD_KEYS`); the cases table gains ``hold_torque``
#: and the status ``cannot_hold`` (gravity and motion). "3": spatial systems: cases gain
#: ``space`` (planar | spatial) and ``volume_linear``, ``volume_angular`` with their errors
#: (null for planar cases; ``volume`` is null for spatial ones); boundary gains ``dz``,
#: ``dalpha_x``, ``dalpha_y``, ``az``, ``alpha_x``, ``alpha_y`` (0 for planar rows) and holds
#: 3 force components per contact for spatial rows; spatial cases have the boundary kinds
#: planar, linear and angular, and null ``class_b_pusher`` and ``class_b_squeeze``. "4": the
#: provenance holds the text of every URDF given by a path (:data:`META_URDFS`), so a spatial
#: case rebuilds from the dataset alone; the tables' columns are those of "3"
SCHEMA_VERSION = "4"
#: the statuses of a case whose numbers are results: ``ok``, and the two whose acceleration
#: set is empty (:data:`EMPTY_STATUSES`: every radius, area and volume is 0); any other status
#: is a failure (null numbers, no boundary or regions rows)
RESULT_STATUSES = ("ok", "cannot_hold", "infeasible")
EMPTY_STATUSES = RESULT_STATUSES[1:]
#: ``format`` of the manifest
FORMAT = "pipeline-dataset"
#: the tables of a dataset, each a directory ``<table>.parquet`` of part files
TABLES = ("cases", "regions", "boundary")
#: write order within a batch: cases last marks the batch done
WRITE_ORDER = ("boundary", "regions", "cases")
#: the manifest's file name in the dataset directory
MANIFEST = "manifest.json"
#: the directory of parts being written (never inside a table directory)
TMP_DIR = ".tmp"
#: the dataset-wide provenance file (a JSON object: ``META_CONFIG_HASH``, ``META_CONFIG_YAML``,
#: ``META_CONFIG_RESOLVED``, ``META_URDFS``, all values strings), written by every run
PROVENANCE = "provenance.json"
#: the lock file (``fcntl.flock``, held by the writing process; JSON: pid, host, started)
LOCK = ".lock"
#: what the manifest records of each written part (under ``parts.<batch>.<table>``): row
#: count, file size in bytes, sha256 of the file (hex)
PART_RECORD_KEYS = ("rows", "bytes", "sha256")

# provenance keys (all values are strings): every part file carries the keys other than
# META_CONFIG_YAML, META_CONFIG_RESOLVED and META_URDFS as Parquet key-value metadata; those
# three (and META_CONFIG_HASH) are kept once per dataset, in PROVENANCE
META_SCHEMA_VERSION = "pipeline.schema_version"
META_VERSION = "pipeline.version"
META_GIT_COMMIT = "pipeline.git_commit"
META_GIT_DIRTY = "pipeline.git_dirty"
META_CONFIG_HASH = "pipeline.config_hash"
#: the sweep config as written (YAML text)
META_CONFIG_YAML = "pipeline.config_yaml"
#: the resolved sweep config (JSON)
META_CONFIG_RESOLVED = "pipeline.config_resolved"
#: ``{library: version}`` (JSON)
META_LIBRARY_VERSIONS = "pipeline.library_versions"
#: ``{sha256: text}`` (JSON) of every URDF file that a spatial case of the dataset gives by
#: path (not the example-robot-data robots given by name, which are read from the installed
#: package): the key is the sha256 (hex) of the text's UTF-8 bytes, the ``urdf_sha256`` of
#: the cases' robots; each distinct file once ("{}" without any)
META_URDFS = "pipeline.urdfs"
#: the prefix of every key above (other keys of a part file are not ours)
META_PREFIX = "pipeline."

_F64 = pa.float64()
_STR = pa.string()
_LIST = pa.list_(pa.float64())
#: Arrow type of a sweep-axis column by the axis's kind of values
AXIS_TYPES = {"double": _F64, "list": _LIST, "string": _STR}

#: columns of ``cases`` before the sweep-axis columns
CASE_FIELDS = [
    ("case_id", _STR), ("case_index", pa.int64()), ("batch", pa.int32()), ("system", _STR),
    ("policy", _STR), ("balance", _STR), ("torque_norm", _STR), ("class_b_pusher", _STR),
    ("class_b_squeeze", _STR), ("mu", _LIST), ("n_robots", pa.int32()), ("status", _STR),
    ("message", _STR), ("area", _F64), ("area_error", _F64), ("volume", _F64),
    ("volume_error", _F64), ("alpha_max", _F64), ("alpha_min", _F64), ("r_min", _F64),
    ("r_max", _F64), ("hold_torque", _F64), ("space", _STR), ("volume_linear", _F64),
    ("volume_linear_error", _F64), ("volume_angular", _F64), ("volume_angular_error", _F64),
]
#: the last column of ``cases``: the resolved case as JSON
CASE_JSON = "case"
#: the cases columns that are not sweep axes (every other column of ``cases`` is one)
CASE_FIXED_COLUMNS = tuple(name for name, _ in CASE_FIELDS) + (CASE_JSON,)
#: the summary numbers of a case (cases columns, null for a failed case)
SUMMARY_KEYS = ("area", "area_error", "volume", "volume_error", "alpha_max", "alpha_min",
                "r_min", "r_max", "hold_torque", "volume_linear", "volume_linear_error",
                "volume_angular", "volume_angular_error")
#: the summary numbers computed only with spatial samples (``samples.spatial > 0``), else null
VOLUME_KEYS = ("volume", "volume_error", "volume_linear", "volume_linear_error",
               "volume_angular", "volume_angular_error")

REGIONS_SCHEMA = pa.schema([
    ("case_id", _STR), ("piece", pa.int32()), ("region", _STR), ("theta_start_deg", _F64),
    ("theta_end_deg", _F64), ("klass", _STR), ("pusher", _STR), ("area", _F64),
    ("ellipse_area", _F64), ("ellipsoid_volume", _F64),
])
BOUNDARY_SCHEMA = pa.schema([
    ("case_id", _STR), ("kind", _STR), ("k", pa.int32()), ("dx", _F64), ("dy", _F64),
    ("dalpha", _F64), ("radius", _F64), ("ax", _F64), ("ay", _F64), ("alpha", _F64),
    ("region", _STR), ("klass", _STR), ("pusher", _STR), ("forces", _LIST), ("torques", _LIST),
    ("internal", _F64), ("dz", _F64), ("dalpha_x", _F64), ("dalpha_y", _F64), ("az", _F64),
    ("alpha_x", _F64), ("alpha_y", _F64),
])
#: the boundary's direction and point columns in the order of a 6-D direction
#: u = (ax, ay, az, alpha_x, alpha_y, alpha_z) (a planar row: (ax, ay, alpha), the rest 0)
DIRECTION_COLUMNS = ("dx", "dy", "dz", "dalpha_x", "dalpha_y", "dalpha")
POINT_COLUMNS = ("ax", "ay", "az", "alpha_x", "alpha_y", "alpha")


def cases_schema(axis_kinds: dict[str, str]) -> pa.Schema:
    """The cases schema: fixed columns, one column per sweep axis (named by its key; axes
    that are fixed columns, e.g. ``policy`` or ``mu``, are not repeated), then ``case``.

    ``axis_kinds``: axis key -> one of :data:`AXIS_TYPES`."""
    fixed = {name for name, _ in CASE_FIELDS}
    axes = [(k, AXIS_TYPES[kind]) for k, kind in axis_kinds.items() if k not in fixed]
    return pa.schema(CASE_FIELDS + axes + [(CASE_JSON, _STR)])


#: the columns every table of a dataset has (``cases`` has the sweep axes besides)
COLUMNS = {"cases": CASE_FIXED_COLUMNS, "regions": tuple(REGIONS_SCHEMA.names),
           "boundary": tuple(BOUNDARY_SCHEMA.names)}
