"""The documentation stays in step with the code: the user guide's scene-key table, the README's
test command (the one .ci/run runs), the README's Python snippet and its printed output, and every
relative link of README.md, CHANGELOG.md, docs/ and the paper runs' notes."""

import contextlib
import io
import re
from pathlib import Path

import pytest

from femshell.io.scene import schema_markdown

ROOT = Path(__file__).resolve().parents[1]
DOCUMENTS = [ROOT / "README.md", ROOT / "CHANGELOG.md", *sorted((ROOT / "docs").glob("*.md")),
             ROOT / "validation" / "reports" / "paper_runs" / "notes.md"]
LINK = re.compile(r"\]\(([^)\s]+)\)")


def test_user_guide_documents_every_scene_key():
    guide = (ROOT / "docs" / "user-guide.md").read_text(encoding="utf-8")
    start = guide.index("<!-- scene-keys")
    end = guide.index("<!-- /scene-keys -->")
    table = guide[guide.index("\n", start) + 1:end].strip()
    assert table == schema_markdown().strip(), \
        "docs/user-guide.md's scene-key table is stale: paste " \
        "femshell.io.scene.schema_markdown() into it"


def test_ci_runs_readme_test_command():
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    ci = (ROOT / ".ci" / "run").read_text(encoding="utf-8")
    command = 'pip install -e ".[test]" && python -m pytest'
    assert command in readme and command in ci.splitlines()[-1]


def _fenced_blocks(text, language):
    return re.findall(rf"```{language}\n(.*?)```", text, flags=re.DOTALL)


def test_readme_snippet_prints_what_readme_says(tmp_path, monkeypatch):
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    (snippet,) = _fenced_blocks(readme, "python")
    section = readme[readme.index(snippet) + len(snippet) + len("```"):]
    expected = _fenced_blocks(section, "")[0].split()
    monkeypatch.chdir(tmp_path)                       # any mesh cache goes to tmp_path
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        exec(compile(snippet, "README.md", "exec"), {})  # noqa: S102 (the README's own code)
    printed = out.getvalue().split()
    assert len(printed) == len(expected)
    for got, want in zip(printed, expected):
        try:
            # forces are printed in full; another BLAS may change the last digits
            assert float(got) == pytest.approx(float(want), rel=1e-9)
        except ValueError:
            assert got == want


def _anchors(markdown):
    """GitHub's heading anchors: lower case, punctuation dropped, spaces to hyphens."""
    headings = re.findall(r"^#+ (.+)$", markdown, flags=re.MULTILINE)
    return {re.sub(r"[^\w\- ]", "", h.strip().lower()).replace(" ", "-") for h in headings}


@pytest.mark.parametrize("document", DOCUMENTS, ids=lambda p: str(p.relative_to(ROOT)))
def test_relative_links_resolve(document):
    text = document.read_text(encoding="utf-8")
    for target in LINK.findall(text):
        if re.match(r"[a-z]+:", target):
            continue                                  # http(s), mailto: not checked here
        path, _, anchor = target.partition("#")
        linked = (document.parent / path).resolve() if path else document
        assert linked.exists(), f"{document.name}: link to missing {target}"
        if anchor and linked.suffix == ".md":
            assert anchor in _anchors(linked.read_text(encoding="utf-8")), \
                f"{document.name}: no heading for #{anchor} in {linked.name}"
