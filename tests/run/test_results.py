"""The result types (RunResult, BudgetResult, UncertaintyResult): keyword-only dataclasses
whose every field is documented, and the API reference renders those documents."""

from __future__ import annotations

import dataclasses
import re
import textwrap

import pytest
from sphinx.cmd.build import build_main
from sphinx.pycode import ModuleAnalyzer

from cosim.budget.chain import BudgetResult
from cosim.run import RunResult
from cosim.uncertainty import UncertaintyResult

RESULTS = [RunResult, BudgetResult, UncertaintyResult]


@pytest.mark.parametrize("cls", RESULTS, ids=lambda c: c.__name__)
def test_a_result_cannot_be_built_positionally(cls):
    missing = dataclasses.MISSING
    required = [
        f.name
        for f in dataclasses.fields(cls)
        if f.default is missing and f.default_factory is missing
    ]
    with pytest.raises(TypeError, match="positional"):
        cls(*[None] * len(required))
    built = cls(**dict.fromkeys(required))  # the same values by name: accepted
    assert all(getattr(built, name) is None for name in required)


def field_docs(cls) -> dict[str, str]:
    """Each field's docstring as autodoc reads it from the source (the string under it)."""
    docs = ModuleAnalyzer.for_module(cls.__module__).find_attr_docs()
    return {f.name: " ".join(docs.get((cls.__name__, f.name), [])) for f in dataclasses.fields(cls)}


@pytest.mark.parametrize("cls", RESULTS, ids=lambda c: c.__name__)
def test_every_field_is_documented(cls):
    assert [name for name, doc in field_docs(cls).items() if not doc.strip()] == []


def test_the_api_reference_renders_every_field(tmp_path):
    """The API pages document a module with autodoc's options of docs/conf.py: built here
    (text) for the result types' modules, each field appears with the first words of its
    docstring under its class."""
    modules = sorted({cls.__module__ for cls in RESULTS})
    (tmp_path / "conf.py").write_text(
        "extensions = ['sphinx.ext.autodoc']\n"
        "autodoc_default_options = {'members': True, 'show-inheritance': True}\n"
        "autodoc_member_order = 'bysource'\n"
        "autodoc_typehints = 'signature'\n"
    )
    pages = "\n".join(f".. automodule:: {m}\n" for m in modules)
    (tmp_path / "index.rst").write_text(textwrap.dedent(f"API\n===\n\n{pages}"))
    out = tmp_path / "_build"
    assert build_main(["-q", "-b", "text", str(tmp_path), str(out)]) == 0
    text = (out / "index.txt").read_text()
    for cls in RESULTS:
        docs = field_docs(cls)
        at = text.index(f"class {cls.__module__}.{cls.__name__}(*")
        # each field an entry of its own under the class: "   name: type", its doc below
        starts = [
            at := re.compile(rf"^   {name}: ", re.M).search(text, at).start() for name in docs
        ]
        for name, start, end in zip(docs, starts, [*starts[1:], len(text)]):
            shown = set(re.findall(r"[A-Za-z]{3,}", text[start:end]))
            assert set(prose_words(docs[name])) <= shown, (cls.__name__, name)


def prose_words(doc: str) -> list[str]:
    """The docstring's words outside its markup (roles and literals render differently)."""
    return re.findall(r"[A-Za-z]{3,}", re.sub(r"(:\w+:)?`[^`]*`+", " ", doc.replace("``", "`")))
