"""README stays in step with the code: the scene-key table and the test command of .ci/run."""

from pathlib import Path

from femshell.io.scene import schema_markdown

ROOT = Path(__file__).resolve().parents[1]


def test_readme_documents_every_scene_key():
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    start = readme.index("<!-- scene-keys")
    end = readme.index("<!-- /scene-keys -->")
    table = readme[readme.index("\n", start) + 1:end].strip()
    assert table == schema_markdown().strip(), \
        "README's scene-key table is stale: paste femshell.io.scene.schema_markdown() into it"


def test_ci_runs_readme_test_command():
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    ci = (ROOT / ".ci" / "run").read_text(encoding="utf-8")
    command = 'pip install -e ".[test]" && python -m pytest'
    assert command in readme and command in ci.splitlines()[-1]
