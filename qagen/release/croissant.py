"""``croissant.json``: the release described in MLCommons Croissant 1.0 (JSON-LD), as the dataset
tracks ask for: its files (each shard with its sha256), and one record set per config: the
questions (one row per question, every split) and the episodes (one row per replay state), with
each column's type, plus the scene-balanced subset's file where the release has it, and one record
set per other config the release carries (``extended``: its question rows, ``extended/<split>/``).

Written from the release's own files (manifest, rules, subset); ``mlcroissant`` validates it
(``tests/qagen/release/test_croissant.py``). Nothing here imports mlcroissant: the metadata is
data, and validating it is a test's job.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path
from typing import Any

import pyarrow as pa

from qagen.plumbing.fileio import write_json
from qagen.plumbing.releases import named_configs, release_rules
from qagen.plumbing.schema import EPISODE_ARROW_SCHEMA, EPISODES_DIR, qa_arrow_schema

from .stats import read_manifest
from .subset import SUBSET_FILE

CROISSANT_FILE = "croissant.json"
CONFORMS_TO = "http://mlcommons.org/croissant/1.0"
# The Croissant 1.0 JSON-LD context (mlcommons/croissant, docs/croissant-spec.md).
CONTEXT = {
    "@language": "en", "@vocab": "https://schema.org/", "citeAs": "cr:citeAs", "column": "cr:column",
    "conformsTo": "dct:conformsTo", "cr": "http://mlcommons.org/croissant/",
    "rai": "http://mlcommons.org/croissant/RAI/", "data": {"@id": "cr:data", "@type": "@json"},
    "dataType": {"@id": "cr:dataType", "@type": "@vocab"}, "dct": "http://purl.org/dc/terms/",
    "examples": {"@id": "cr:examples", "@type": "@json"}, "extract": "cr:extract", "field": "cr:field",
    "fileProperty": "cr:fileProperty", "fileObject": "cr:fileObject", "fileSet": "cr:fileSet",
    "format": "cr:format", "includes": "cr:includes", "isLiveDataset": "cr:isLiveDataset",
    "jsonPath": "cr:jsonPath", "key": "cr:key", "md5": "cr:md5", "parentField": "cr:parentField",
    "path": "cr:path", "recordSet": "cr:recordSet", "references": "cr:references", "regex": "cr:regex",
    "repeated": "cr:repeated", "replace": "cr:replace", "sc": "https://schema.org/",
    "separator": "cr:separator", "source": "cr:source", "subField": "cr:subField",
    "transform": "cr:transform",
}
PARQUET = "application/x-parquet"
_TYPES = {pa.string(): "sc:Text", pa.int32(): "sc:Integer", pa.float64(): "sc:Float"}
QUESTION_DOCS = {
    "question_id": "{episode_id}/{qtype}/{k:02d}, unique in the release",
    "evidence_states": "state_idx of the episode's rows (the episodes record set) that support the answer; "
                       "empty for a sure absence",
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


def croissant(release: str | os.PathLike, *, name: str | None = None) -> dict[str, Any]:
    """The release's Croissant metadata (a JSON-LD document)."""
    release = Path(release)
    manifest = read_manifest(release)
    rules = release_rules(release, manifest)
    version = str(manifest.get("generator_version", "0"))
    files: list[dict[str, Any]] = []
    for sh in manifest["shards"] + manifest.get("episode_shards", []):
        files.append({"@type": "cr:FileObject", "@id": sh["path"], "name": sh["path"],
                      "contentUrl": sh["path"],
                      "encodingFormat": PARQUET, "sha256": sh["sha256"]})
    questions = {"@type": "cr:FileSet", "@id": "question-shards", "name": "question-shards",
                 "description": "the question rows of every split (<split>/part-NNNNN.parquet)",
                 "encodingFormat": PARQUET,
                 "includes": [f"{s}/*.parquet" for s in sorted(manifest["splits"])]}
    record_sets = [{
        "@type": "cr:RecordSet", "@id": "questions", "name": "questions",
        "description": "one row per question (or summary prompt) about one ALFRED episode",
        "key": {"@id": "questions/question_id"},
        "field": _fields("questions", "question-shards", qa_arrow_schema(rules["columns"]), QUESTION_DOCS),
    }]
    distribution = [*files, questions]
    if manifest.get("episode_shards"):
        distribution.append({"@type": "cr:FileSet", "@id": "episode-shards", "name": "episode-shards",
                             "description": "the episode rows of every split "
                                            "(episodes/<split>/part-NNNNN.parquet)",
                             "encodingFormat": PARQUET, "includes": f"{EPISODES_DIR}/*/*.parquet"})
        record_sets.append({
            "@type": "cr:RecordSet", "@id": "episodes", "name": "episodes",
            "description": "one row per replay state of each episode: what a model with perfect "
                           "perception knows",
            "field": _fields("episodes", "episode-shards", EPISODE_ARROW_SCHEMA, EPISODE_DOCS),
        })
    for cname, entry in sorted(named_configs(manifest).items()):
        folder = Path(entry["path"]).parent.as_posix()
        sub = read_manifest(release / folder)
        paths = [(f"{folder}/{sh['path']}", sh["sha256"]) for sh in sub["shards"]]
        distribution += [{"@type": "cr:FileObject", "@id": path, "name": path, "contentUrl": path,
                          "encodingFormat": PARQUET, "sha256": sha} for path, sha in paths]
        distribution.append({"@type": "cr:FileSet", "@id": f"{cname}-shards", "name": f"{cname}-shards",
                             "description": f"the question rows of the {cname} config, every split "
                                            f"({folder}/<split>/part-NNNNN.parquet)",
                             "encodingFormat": PARQUET,
                             "includes": [f"{folder}/{s}/*.parquet" for s in sorted(sub["splits"])]})
        types = sorted({q for m in sub["splits"].values() for q, n in m.get("counts", {}).items() if n})
        record_sets.append({
            "@type": "cr:RecordSet", "@id": cname, "name": cname,
            "description": f"one row per question of the {cname} config ({', '.join(types)}); its "
                           "evidence_states index the same episode's rows of the episodes record set",
            "key": {"@id": f"{cname}/question_id"},
            "field": _fields(cname, f"{cname}-shards",
                             qa_arrow_schema(release_rules(release / folder, sub)["columns"]), QUESTION_DOCS),
        })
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
        "name": name or f"qagen-alfred-{release.name}",
        "description": "Questions and summaries about a virtual robot's past actions, generated from the "
                       "ALFRED episodes (DeChant, Akinola & Bauer, 2023), with the episodes' replay states "
                       "that support each answer.",
        "license": "https://opensource.org/licenses/MIT",
        "url": "https://github.com/askforalfred/alfred",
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
