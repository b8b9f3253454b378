"""The file formats as pydantic models: `manipctl schema` prints valid JSON Schema,
every shipped file satisfies it, the reference docs are generated from it, and the
loader's errors name the field by its dotted path."""

import copy
import json
import tomllib
from importlib import resources
from pathlib import Path

import jsonschema
import pytest

from manipctl.cli import main
from manipctl.errors import InputError
from manipctl.scenarios import builtin_names, parse_scenario
from manipctl.schemas import FORMATS, json_schema, markdown
from manipctl.sweep import builtin_sweeps

DOCS = Path(__file__).resolve().parents[1] / "docs" / "formats"


def _shipped(kind: str) -> dict:
    folder = resources.files("manipctl") / ("scenarios" if kind == "scenario" else "sweeps")
    names = builtin_names() if kind == "scenario" else builtin_sweeps()
    return {n: tomllib.loads((folder / f"{n}.toml").read_text()) for n in names}


@pytest.mark.parametrize("kind", list(FORMATS))
def test_schema_command_prints_valid_json_schema(kind, capsys):
    assert main(["schema", kind]) == 0
    schema = json.loads(capsys.readouterr().out)
    jsonschema.Draft202012Validator.check_schema(schema)  # raises if it is not JSON Schema
    assert schema == json_schema(kind)


@pytest.mark.parametrize("kind", list(FORMATS))
def test_every_shipped_file_satisfies_the_schema(kind):
    validator = jsonschema.Draft202012Validator(json_schema(kind))
    files = _shipped(kind)
    assert len(files) >= (20 if kind == "scenario" else 3)
    for name, doc in files.items():
        errors = list(validator.iter_errors(doc))
        assert not errors, (name, errors[0].message)


def test_the_schema_refuses_what_the_loader_refuses():
    """The JSON Schema is the loader's, not a looser copy: the same bad edits fail both."""
    validator = jsonschema.Draft202012Validator(json_schema("scenario"))
    good = _shipped("scenario")["adaptive-tracking"]
    edits = {
        "unknown key": lambda d: d["controller"].update(Kd=1),
        "unknown law": lambda d: d["controller"].update(law="lqr"),
        "gain as text": lambda d: d["controller"].update(Ks=True),
        "missing gain": lambda d: d["controller"].pop("Ks"),
        "unknown claim kind": lambda d: d["claims"].append({"kind": "converges"}),
        "claim missing threshold": lambda d: d["claims"].append({"kind": "error_below"}),
        "bad mode": lambda d: d["simulation"].update(mode="euler"),
        "no t_final": lambda d: d["simulation"].pop("t_final"),
    }
    for label, edit in edits.items():
        doc = copy.deepcopy(good)
        edit(doc)
        assert not validator.is_valid(doc), label
        with pytest.raises(InputError):
            parse_scenario(doc)


@pytest.mark.parametrize("kind", list(FORMATS))
def test_reference_docs_are_generated_from_the_schema(kind):
    page = (DOCS / f"{kind}.md").read_text()
    assert page == markdown(kind), f"docs/formats/{kind}.md is stale: run manipctl schema {kind} --markdown"
    schema = json_schema(kind)
    for name, table in schema["$defs"].items():  # every table and every key is documented
        assert f"### {name}" in page
        for key in table.get("properties", {}):
            assert f"| `{key}` |" in page, (name, key)


@pytest.mark.parametrize(
    "edit,path",
    [
        (lambda d: d["controller"].update(Ks=[[1, 2], [3]]), "controller.Ks"),
        (lambda d: d["controller"].update(Ks=[15, "x"]), "controller.Ks[1]"),
        (lambda d: d["controller"].pop("law"), "controller.law: missing"),
        (lambda d: d.update(claims=[{"kind": "versus", "metric": "final_error", "other": 5,
                                     "relation": "<"}]), "claims[0].other"),  # fmt: skip
        (lambda d: d["claims"].append({"kind": "error_window", "window": [2, 1], "threshold": 1}),
         "claims[4].window"),  # fmt: skip
        (lambda d: d["reference"].update(kind="trig"), "reference.offset: missing"),
        (lambda d: d["controller"]["projection"].update(layer="wide"), "controller.projection.layer"),
        (lambda d: d["plant"].update(lc2=5.0), "plant.lc2"),
    ],
)
def test_errors_name_the_dotted_path(edit, path):
    doc = copy.deepcopy(_shipped("scenario")["adaptive-tracking-projection"])
    edit(doc)
    with pytest.raises(InputError) as info:
        parse_scenario(doc)
    msg = str(info.value)
    assert msg.startswith(path) and "\n" not in msg, msg


def test_lambda_is_read_as_lam_with_a_notice():
    doc = copy.deepcopy(_shipped("scenario")["adaptive-tracking"])
    lam = doc["controller"].pop("lam")
    doc["controller"]["lambda"] = lam
    sc = parse_scenario(doc)
    assert sc.controller_args["lam"] == lam and sc.controller().lam == lam
    assert len(sc.notices) == 1 and sc.notices[0].startswith("controller.lambda: read as")
    doc["controller"]["lam"] = lam  # both spellings at once: which one is meant?
    with pytest.raises(InputError, match=r"^controller\.lambda: given twice"):
        parse_scenario(doc)
