"""``croissant.json``: the release described in MLCommons Croissant 1.0 (JSON-LD), as the dataset
tracks ask for: its files (each shard with its sha256), and one record set per config the card
declares to ``load_dataset`` (:func:`qagen.release.card_tables.hf_configs`): the questions (one
row per question, every split), their annotations (from generator 7: the analysis columns, keyed
by ``question_id``), the episodes (one row per replay state), and the same for every config folder
the release carries (``extended``, ``extended_annotations``, ``extended_episodes``), each field
typed from its shards; plus the scene-balanced subset's file where the release has it.

Its name is the release's (``qagen-alfred-v7``, the staging folder's ``.tmp`` left out), its url the
release folder itself (relative: the metadata sits in it, and the project names no host of its
own), and its datePublished the day the release is made: ``SOURCE_DATE_EPOCH`` where set (as
reproducible builds do), else the date an earlier ``croissant.json`` of the folder already gives
(so rewriting it changes no byte), else today (UTC).

Written from the release's own files (manifest, shards, subset); ``mlcroissant`` validates it
with no warnings (``tests/qagen/release/test_croissant.py``). Nothing here imports mlcroissant: the
metadata is data, and validating it is a test's job.
"""

from __future__ import annotations

import datetime as dt
import hashlib
import os
import re
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq

from qagen.plumbing.fileio import read_json, write_json

from .configs import DATA_CONFIGS, config_folders, config_name, data_files
from .stats import read_manifest
from .subset import SUBSET_FILE

CROISSANT_FILE = "croissant.json"
CONFORMS_TO = "http://mlcommons.org/croissant/1.0"
# The Croissant 1.0 JSON-LD context (mlcommons/croissant, docs/croissant-spec.md), every key the
# spec's context has (mlcroissant warns of a context that lacks one).
CONTEXT = {
    "@language": "en", "@vocab": "https://schema.org/", "citeAs": "cr:citeAs", "column": "cr:column",
    "conformsTo": "dct:conformsTo", "cr": "http://mlcommons.org/croissant/",
    "rai": "http://mlcommons.org/croissant/RAI/", "data": {"@id": "cr:data", "@type": "@json"},
    "dataType": {"@id": "cr:dataType", "@type": "@vocab"}, "dct": "http://purl.org/dc/terms/",
    "equivalentProperty": "cr:equivalentProperty", "examples": {"@id": "cr:examples", "@type": "@json"},
    "extract": "cr:extract", "field": "cr:field",
    "fileProperty": "cr:fileProperty", "fileObject": "cr:fileObject", "fileSet": "cr:fileSet",
    "format": "cr:format", "includes": "cr:includes", "isLiveDataset": "cr:isLiveDataset",
    "jsonPath": "cr:jsonPath", "key": "cr:key", "md5": "cr:md5", "parentField": "cr:parentField",
    "path": "cr:path", "recordSet": "cr:recordSet", "references": "cr:references", "regex": "cr:regex",
    "repeated": "cr:repeated", "replace": "cr:replace", "samplingRate": "cr:samplingRate",
    "sc": "https://schema.org/",
    "separator": "cr:separator", "source": "cr:source", "subField": "cr:subField",
    "transform": "cr:transform",
}
PARQUET = "application/x-parquet"
STAGING_SUFFIX = ".tmp"  # make release writes releases/vN.tmp, then moves it to releases/vN
_TYPES = {pa.string(): "sc:Text", pa.int32(): "sc:Integer", pa.float64(): "sc:Float"}
QUESTION_DOCS = {
    "question_id": "{episode_id}/{qtype}/{k:02d}, unique in the release",
    "evidence_states": "state_idx of the episode's rows (the episodes record set) that support the answer; "
                       "empty for a sure absence",
}
RECORD_DOCS = {
    "question": "one row per question (or summary prompt) about one ALFRED episode: what a model may "
                "read, and the answer",
    "annotation": "the analysis columns of the question rows, row for row (keyed by question_id): what "
                  "the generator knew of the answer and the plan; for error analysis, never a model input",
    "episode": "one row per replay state of each episode: what a model with perfect perception knows",
}
EPISODE_DOCS = {
    "state_idx": "state k: low action k is taken from it; the last state is the final one",
    "high_idx": "the plan step of the low action taken from the state",
    "action": "AI2-THOR action taken from the state (End for the final state)",
    "action_targets": "the action's target type, then its receptacle's",
    "seen_types": "object types surely seen at this state",
    "seen_object_ids": "AI2-THOR objectIds of the objects surely seen at this state",
    "uncertain_types": "types that may be in view at this state but are not surely seen",
    "frame": "ALFRED's image_name of the frame that shows this state",
}


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _fields(record: str, fileset: str, schema: pa.Schema, docs: dict[str, str]) -> list[dict[str, Any]]:
    out = []
    for f in schema:
        repeated = pa.types.is_list(f.type)
        item = f.type.value_type if repeated else f.type
        field: dict[str, Any] = {
            "@type": "cr:Field", "@id": f"{record}/{f.name}", "name": f.name,
            "dataType": _TYPES[item],
            "source": {"fileSet": {"@id": fileset}, "extract": {"column": f.name}},
        }
        if docs.get(f.name):
            field["description"] = docs[f.name]
        if repeated:
            field["repeated"] = True
        out.append(field)
    return out


def _name(release: Path) -> str:
    """The release's name: its folder's, less the staging suffix ``make release`` writes it under."""
    return release.name.removesuffix(STAGING_SUFFIX)


def date_published(release: Path) -> str:
    """The day the release is made (see the module docstring), ISO 8601."""
    epoch = os.environ.get("SOURCE_DATE_EPOCH")
    if epoch:
        return dt.datetime.fromtimestamp(int(epoch), dt.UTC).date().isoformat()
    old = release / CROISSANT_FILE
    if old.is_file():
        date = read_json(old).get("datePublished")
        if isinstance(date, str) and re.fullmatch(r"\d{4}-\d{2}-\d{2}", date):
            return date
    return dt.datetime.now(dt.UTC).date().isoformat()


def _config_parts(release: Path, name: str, manifest: dict[str, Any], files: dict[str, str],
                  key: str, prefix: str) -> tuple[list[dict[str, Any]], dict[str, Any]]:
    """The FileObjects, FileSet and RecordSet of one config: ``name`` (a card config's), its shards
    as ``manifest[key]`` lists them, ``prefix`` the folder they are relative to."""
    entries = manifest.get(key, [])
    objects = [{"@type": "cr:FileObject", "@id": prefix + e["path"], "name": prefix + e["path"],
                "contentUrl": prefix + e["path"], "encodingFormat": PARQUET, "sha256": e["sha256"]}
               for e in entries]
    kind = {"shards": "question", "annotation_shards": "annotation", "episode_shards": "episode"}[key]
    fileset = {"@type": "cr:FileSet", "@id": f"{name}-files", "name": f"{name}-files",
               "description": f"the {kind} rows of the {name} config, every split",
               "encodingFormat": PARQUET, "includes": list(files.values())}
    schema = pq.read_schema(release / prefix / entries[0]["path"])
    docs = {"question": QUESTION_DOCS, "annotation": QUESTION_DOCS, "episode": EPISODE_DOCS}[kind]
    record: dict[str, Any] = {"@type": "cr:RecordSet", "@id": name, "name": name,
                              "description": RECORD_DOCS[kind],
                              "field": _fields(name, fileset["@id"], schema, docs)}
    if kind != "episode":
        record["key"] = {"@id": f"{name}/question_id"}
    return [*objects, fileset], record


def croissant(release: str | os.PathLike, *, name: str | None = None) -> dict[str, Any]:
    """The release's Croissant metadata (a JSON-LD document)."""
    release = Path(release)
    manifest = read_manifest(release)
    version = str(manifest.get("generator_version", "0"))
    distribution: list[dict[str, Any]] = []
    record_sets: list[dict[str, Any]] = []
    folders = [("", "", manifest)] + [(n, f.relative_to(release).as_posix() + "/", read_manifest(f))
                                      for n, f in config_folders(release, manifest).items()]
    for tag, prefix, m in folders:  # the release folder's own configs, then each config folder's
        for kind, key in DATA_CONFIGS:
            files = data_files(m, key)
            if files:
                config = config_name(kind, tag)
                objs, record = _config_parts(release, "questions" if config == "default" else config, m,
                                             {s: prefix + f for s, f in files.items()}, key, prefix)
                distribution += objs
                record_sets.append(record)
    if (release / SUBSET_FILE).is_file():
        distribution.append({"@type": "cr:FileObject", "@id": SUBSET_FILE, "name": SUBSET_FILE,
                             "contentUrl": SUBSET_FILE, "encodingFormat": "application/json",
                             "description": "the scene-balanced evaluation subset of valid_seen "
                                            "(question ids)",
                             "sha256": _sha256(release / SUBSET_FILE)})
    return {
        "@context": CONTEXT,
        "@type": "sc:Dataset",
        "conformsTo": CONFORMS_TO,
        "name": name or f"qagen-alfred-{_name(release)}",
        "description": "Questions and summaries about a virtual robot's past actions, generated from the "
                       "ALFRED episodes (DeChant, Akinola & Bauer, 2023), with the episodes' replay states "
                       "that support each answer.",
        "license": "https://opensource.org/licenses/MIT",
        "url": "./",
        "datePublished": date_published(release),
        "version": f"{version}.0" if version.count(".") == 1 else version,
        "citeAs": "DeChant, Akinola and Bauer. Learning to Summarize and Answer Questions about a Virtual "
                  "Robot's Past Actions. Autonomous Robots, 2023. arXiv:2306.09922",
        "distribution": distribution,
        "recordSet": record_sets,
    }


def write_croissant(release: str | os.PathLike) -> Path:
    """Write ``<release>/croissant.json``; return its path."""
    path = Path(release) / CROISSANT_FILE
    write_json(path, croissant(release))
    return path


__all__ = ["CROISSANT_FILE", "croissant", "write_croissant"]
