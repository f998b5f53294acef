"""The client's models cannot drift from the API: each model of overture_client.models is
compared, field by field, with its schema in the committed openapi/openapi.json (which
tests/service/test_openapi.py holds equal to what the service serves).

Names: the same properties on both sides. Required: what the client requires, the document
requires. Types: every type the document allows is one the client accepts, compared as
normalised JSON-schema shapes (``$ref`` by schema name, unions as sets, enums as value sets,
arrays by their items). One widening is deliberate: a string enum of the document may be a
plain string in the client (a format a newer service adds needs no new client).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest
from pydantic import BaseModel

from overture_client.models import SCHEMAS

DOCUMENT = json.loads(
    (Path(__file__).resolve().parents[2] / "openapi" / "openapi.json").read_text()
)
COMPONENTS = DOCUMENT["components"]["schemas"]
DOC_NAME = {model.__name__: name for name, model in SCHEMAS.items()}

Shape = Any


def shape(schema: dict[str, Any], rename: dict[str, str]) -> frozenset[Shape]:
    """The set of alternatives a JSON schema allows, each a hashable shape."""
    if "$ref" in schema:
        name = schema["$ref"].rsplit("/", 1)[-1]
        return frozenset({("ref", rename.get(name, name))})
    for union in ("anyOf", "oneOf"):
        if union in schema:
            return frozenset().union(*(shape(member, rename) for member in schema[union]))
    if "enum" in schema:
        values = frozenset(v for v in schema["enum"] if v is not None)
        nullable = {("null",)} if None in schema["enum"] else set()
        return frozenset({("enum", values), *nullable})
    if "const" in schema:
        return frozenset({("enum", frozenset({schema["const"]}))})
    types = schema.get("type")
    if types is None:
        return frozenset({("any",)})
    alternatives: set[Shape] = set()
    for kind in [types] if isinstance(types, str) else types:
        if kind == "array":
            alternatives.add(("array", shape(schema.get("items", {}), rename)))
        elif kind == "string" and schema.get("format") == "date-time":
            alternatives.add(("string", "date-time"))
        else:
            alternatives.add((kind,))
    return frozenset(alternatives)


def accepts(client: frozenset[Shape], doc_alternative: Shape) -> bool:
    if doc_alternative in client or ("any",) in client:
        return True
    kind = doc_alternative[0]
    if kind == "enum" and all(isinstance(v, str) for v in doc_alternative[1]):
        return ("string",) in client
    if kind == "integer":
        return ("number",) in client
    if kind == "array":
        return any(
            c[0] == "array" and all(accepts(c[1], item) for item in doc_alternative[1])
            for c in client
        )
    return False


def client_schema(model: type[BaseModel]) -> dict[str, Any]:
    return model.model_json_schema(ref_template="#/components/schemas/{model}")


@pytest.mark.parametrize("name", sorted(SCHEMAS))
def test_the_model_has_the_fields_of_its_schema(name: str) -> None:
    assert name in COMPONENTS, f"openapi.json has no schema {name!r} any more"
    documented = COMPONENTS[name]
    ours = client_schema(SCHEMAS[name])
    assert sorted(ours["properties"]) == sorted(documented["properties"]), (
        f"overture_client.models.{SCHEMAS[name].__name__} and the API's {name} differ: "
        "add or remove the fields in overture_client/models.py"
    )
    extra_required = set(ours.get("required", ())) - set(documented.get("required", ()))
    assert extra_required == set(), f"the client requires what the API may leave out: {name}"


@pytest.mark.parametrize("name", sorted(SCHEMAS))
def test_the_model_accepts_every_type_its_schema_allows(name: str) -> None:
    documented = COMPONENTS[name]["properties"]
    ours = client_schema(SCHEMAS[name])["properties"]
    for field, schema in documented.items():
        client = shape(ours[field], DOC_NAME)
        for alternative in shape(schema, {}):
            assert accepts(client, alternative), (
                f"{name}.{field}: the API may send {alternative}, the client takes {client}"
            )


def test_every_schema_a_model_refers_to_is_a_model_too() -> None:
    for name, model in SCHEMAS.items():
        for prop in client_schema(model)["properties"].values():
            for alternative in shape(prop, DOC_NAME):
                if alternative[0] == "ref":
                    assert alternative[1] in SCHEMAS, f"{name} refers to {alternative[1]}"


def test_the_check_sees_a_drift() -> None:
    # The comparison itself must fail on a renamed field and on a changed type.
    progress = COMPONENTS["Progress"]["properties"]
    ours = client_schema(SCHEMAS["Progress"])["properties"]
    assert not accepts(shape(ours["frames_done"], DOC_NAME), ("string",))
    assert accepts(shape(ours["eta_seconds"], DOC_NAME), ("null",))
    assert sorted(ours) == sorted(progress)
    assert "frames" not in ours
