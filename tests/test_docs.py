"""The documentation is true: the README's example commands run as written on the bundled data, its
exit-code table is the CLI's, the JSON Schemas in docs/schemas/ hold for real outputs, and the docs speak
of the product only."""

from __future__ import annotations

import json
import re
import shlex
import subprocess
import sys
from pathlib import Path

import jsonschema
import pytest

from printprep.errors import EXIT_CODES

from conftest import MESHES, invoke

ROOT = Path(__file__).resolve().parent.parent
README = (ROOT / "README.md").read_text()
SCHEMAS = ROOT / "docs" / "schemas"


def _examples() -> list[str]:
    """The commands of the README's ```bash blocks (the examples; the set-up commands are plain blocks)."""
    blocks = re.findall(r"```bash\n(.*?)```", README, re.S)
    return [line.strip() for block in blocks for line in block.splitlines() if line.strip() and not line.startswith("#")]


def test_the_readme_has_examples_for_every_task() -> None:
    commands = {shlex.split(c)[1] for c in _examples()}
    assert commands >= {"run", "mesh", "info", "validate", "repair", "profiles", "export", "report", "batch", "alphas"}


@pytest.mark.slow
def test_the_readme_examples_run_as_written(tmp_path) -> None:
    for folder in ("examples", "tests"):
        (tmp_path / folder).symlink_to(ROOT / folder)
    for command in _examples():
        words = shlex.split(command)
        done = subprocess.run([sys.executable, "-m", *words], cwd=tmp_path, capture_output=True, text=True, timeout=300)
        expected = 3 if "--alpha median" in command else 0  # the paper's crust: written as asked, not printable
        assert done.returncode == expected, (command, done.stdout[-2000:], done.stderr[-2000:])
        for flag in ("-o", "--preview"):
            if flag in words:
                target = tmp_path / words[words.index(flag) + 1]
                assert target.exists() and (target.is_file() or any(target.iterdir())), (command, target)


def test_the_exit_code_table_is_the_clis() -> None:
    table = dict(re.findall(r"^\| (\d) \| ([^|]+?) \|", README, re.M))
    assert {int(k): v for k, v in table.items()} == EXIT_CODES
    from typer.testing import CliRunner

    from printprep.cli import app

    helptext = " ".join(CliRunner().invoke(app, ["--help"]).output.split())
    for code, meaning in EXIT_CODES.items():
        assert f"{code} {meaning}" in helptext


def _schema(name: str) -> dict:
    return json.loads((SCHEMAS / f"{name}.schema.json").read_text())


@pytest.mark.parametrize("name", ["trimesh_20mm-xyz-cube.stl", "admesh_conveyor.stl"])
def test_the_validation_schema_holds(runner, name: str) -> None:
    result = invoke(runner, "validate", MESHES / name, "--profile", "prusa-mk4", "--json")
    jsonschema.validate(json.loads(result.stdout), _schema("validation"))


def test_the_sidecar_and_report_schemas_hold(runner, tmp_path) -> None:
    result = invoke(runner, "run", MESHES / "trimesh_20mm-xyz-cube.stl", "--profile", "prusa-mk4", "-o", tmp_path, "--no-pictures")
    assert result.exit_code == 0, result.output
    jsonschema.validate(json.loads((tmp_path / "trimesh_20mm-xyz-cube.json").read_text()), _schema("sidecar"))
    jsonschema.validate(json.loads((tmp_path / "trimesh_20mm-xyz-cube.report.json").read_text()), _schema("report"))
    bad = json.loads((tmp_path / "trimesh_20mm-xyz-cube.json").read_text())
    del bad["volume_mm3"]
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate(bad, _schema("sidecar"))


def test_the_docs_speak_of_the_product_only() -> None:
    files = [ROOT / "README.md", ROOT / "CHANGELOG.md", ROOT / "benchmarks" / "README.md", *(ROOT / "docs").rglob("*.md"),
             *(ROOT / "printprep").rglob("*.py"), *(ROOT / "benchmarks").glob("*.py")]
    offenders = [f"{f.relative_to(ROOT)}: {line.strip()}" for f in files for line in f.read_text().splitlines()
                 if re.search(r"\bsessions?\b|\bissue \d|the issue's", line, re.I) and 'scope="session"' not in line]
    assert not offenders, offenders
