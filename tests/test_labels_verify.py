"""Tamper-evident history: revision hashes, `label verify`, the head hash, and the labels' imports."""

from __future__ import annotations

import ast
import json
import sqlite3
from pathlib import Path

import pytest
from click.testing import CliRunner

from sonarlab.cli import main
from sonarlab.cli.label import label as label_group
from sonarlab.errors import LabelStoreError
from sonarlab.labels import LabelStore
from sonarlab.labels.revision import revision_sha256
from sonarlab.labels.schema import SCHEMA_VERSION, migrate

SHA = "ab" * 32
LABELS = Path(__file__).resolve().parent.parent / "sonarlab" / "labels"


def _store(path: Path) -> None:
    """Three scans; the second corrected twice, the third retracted."""
    with LabelStore(path) as store:
        store.add(SHA, 100, pipe_angle_rad=0.1, t_start_ns=50, t_end_ns=150, annotator="a")  # 1
        store.add(SHA, 300, pipe_angle_rad=-0.2, t_start_ns=250, t_end_ns=350, annotator="a")  # 2
        store.add(SHA, 300, pipe_angle_rad=-0.3, annotator="b")  # 3 supersedes 2
        store.add(SHA, 500, kind="absent", t_start_ns=450, t_end_ns=550, annotator="a")  # 4
        store.add(SHA, 300, pipe_angle_rad=-0.25, annotator="c")  # 5 supersedes 3
        store.retract(SHA, 500, annotator="a")  # 6 supersedes 4


def _replace(path: Path, rid: int, **changes: object) -> None:
    """Rewrite a revision in place the way any SQLite client can: INSERT OR REPLACE."""
    conn = sqlite3.connect(path, isolation_level=None)
    conn.row_factory = sqlite3.Row
    row = dict(conn.execute("SELECT * FROM annotations WHERE id = ?", (rid,)).fetchone())
    row.update(changes)
    names = list(row)
    conn.execute(
        f"INSERT OR REPLACE INTO annotations ({', '.join(names)}) VALUES ({', '.join('?' * len(names))})",
        [row[n] for n in names],
    )
    conn.close()


def test_an_untouched_store_verifies(tmp_path: Path) -> None:
    path = tmp_path / "labels.db"
    _store(path)
    with LabelStore(path, read_only=True) as store:
        found = store.verify()
        assert found.ok
        assert found.first_bad is None
        assert found.n_revisions == 6
        assert found.n_chains == 3
        assert found.head_sha256 == store.head_sha256()


def test_each_revision_hashes_its_content_and_its_parent(tmp_path: Path) -> None:
    path = tmp_path / "labels.db"
    _store(path)
    with LabelStore(path, read_only=True) as store:
        rows = {r["id"]: r for r in store.revisions()}
    assert rows[2]["revision_sha256"] == revision_sha256(rows[2], None)
    assert rows[3]["revision_sha256"] == revision_sha256(rows[3], rows[2]["revision_sha256"])
    assert rows[3]["revision_sha256"] != revision_sha256(rows[3], None)
    assert len({r["revision_sha256"] for r in rows.values()}) == 6


def test_insert_or_replace_rewriting_a_revision_is_named_by_verify(tmp_path: Path) -> None:
    path = tmp_path / "labels.db"
    _store(path)
    _replace(path, 3, pipe_angle_rad=0.4, side="right")  # the append-only triggers let this through
    with LabelStore(path, read_only=True) as store:
        assert store.labels(SHA)["pipe_angle_rad"].tolist() != []  # still readable
        found = store.verify()
    assert not found.ok
    assert found.first_bad == 3
    assert found.problems[0].startswith("revision 3 does not match its hash")
    result = CliRunner().invoke(main, ["label", "verify", "--store", str(path)])
    assert result.exit_code == 1
    assert result.stderr.count("\n") == 1
    assert "revision 3 does not match its hash" in result.stderr
    assert str(path) in result.stderr


def test_a_rewrite_with_a_recomputed_hash_is_found_at_its_successor(tmp_path: Path) -> None:
    path = tmp_path / "labels.db"
    _store(path)
    with LabelStore(path, read_only=True) as store:
        rows = {r["id"]: r for r in store.revisions()}
        before = store.head_sha256()
    forged = dict(rows[3], pipe_angle_rad=0.4, side="right")
    _replace(
        path,
        3,
        pipe_angle_rad=0.4,
        side="right",
        revision_sha256=revision_sha256(forged, rows[2]["revision_sha256"]),
    )
    with LabelStore(path, read_only=True) as store:
        found = store.verify()
        assert store.head_sha256() != before  # what an evaluation recorded no longer matches
    assert found.first_bad == 5
    assert "revision 5 does not match its hash: it, or the revision it supersedes" in found.problems[0]


def test_a_replace_that_removes_a_revision_leaves_a_gap_verify_names(tmp_path: Path) -> None:
    path = tmp_path / "labels.db"
    _store(path)
    # Revision 5 takes over revision 3's link (supersedes is UNIQUE): REPLACE deletes revision 5.
    conn = sqlite3.connect(path, isolation_level=None)
    conn.row_factory = sqlite3.Row
    row = dict(conn.execute("SELECT * FROM annotations WHERE id = 5").fetchone())
    row.update(id=7, created_at="2030-01-01T00:00:00.000000Z")
    names = list(row)
    conn.execute(
        f"INSERT OR REPLACE INTO annotations ({', '.join(names)}) VALUES ({', '.join('?' * len(names))})",
        [row[n] for n in names],
    )
    conn.close()
    with LabelStore(path, read_only=True) as store:
        found = store.verify()
    assert found.first_bad == 5
    assert found.problems[0] == "revision 5 is missing: it was removed after it was written"
    assert any(p.startswith("revision 7 does not match its hash") for p in found.problems)


def test_a_plain_insert_without_a_hash_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "labels.db"
    _store(path)
    conn = sqlite3.connect(path, isolation_level=None)
    with pytest.raises(sqlite3.IntegrityError, match="revision_sha256"):
        conn.execute(
            "INSERT INTO annotations (log_sha256, label_set, t_ns, kind, pipe_angle_rad, annotator, source, "
            "tool, tool_version, created_at) VALUES (?, 'default', 900, 'pipe_angle', 0.1, 'x', 'manual', "
            "'sonarlab', '0', '2030-01-01T00:00:00Z')",
            (SHA,),
        )
    conn.close()


def test_the_migration_hashes_the_revisions_already_stored(tmp_path: Path) -> None:
    old = tmp_path / "v3.db"
    conn = sqlite3.connect(old, isolation_level=None)
    assert migrate(conn, str(old), upto=3) == 3
    conn.execute("INSERT INTO logs (sha256, first_seen_at) VALUES (?, '2026-01-01T00:00:00Z')", (SHA,))
    cols = (
        "log_sha256, label_set, t_ns, kind, pipe_angle_rad, side, annotator, source, tool, tool_version, "
        "created_at, supersedes"
    )
    for i, (angle, parent) in enumerate(((0.1, None), (0.2, 1), (-0.3, 2))):
        conn.execute(
            f"INSERT INTO annotations ({cols}) VALUES (?, 'default', 100, 'pipe_angle', ?, ?, 'old', "
            "'manual', 'sonarlab', '0.0.1', ?, ?)",
            (SHA, angle, "right" if angle > 0 else "left", f"2026-01-01T00:00:0{i}Z", parent),
        )
    conn.close()
    with LabelStore(old, read_only=True) as store:
        with pytest.raises(LabelStoreError, match="schema version 3, from before revision hashes"):
            store.verify()
        head_before = store.head_sha256()
    with LabelStore(old) as store:
        assert store.schema_version == SCHEMA_VERSION
        found = store.verify()
        rows = store.revisions()
    assert found.ok
    assert found.head_sha256 == head_before  # an old store is hashed as it will be migrated
    assert rows[2]["revision_sha256"] == revision_sha256(
        rows[2], revision_sha256(rows[1], revision_sha256(rows[0], None))
    )
    # still append-only after the migration (it lifted the UPDATE trigger to fill the column)
    conn = sqlite3.connect(old, isolation_level=None)
    with pytest.raises(sqlite3.IntegrityError, match="append-only"):
        conn.execute("UPDATE annotations SET pipe_angle_rad = 0")
    conn.close()


def test_head_hash_changes_with_every_revision(tmp_path: Path) -> None:
    path = tmp_path / "labels.db"
    with LabelStore(path) as store:
        heads = {store.head_sha256()}
        store.add(SHA, 100, pipe_angle_rad=0.1)
        heads.add(store.head_sha256())
        store.add(SHA, 100, pipe_angle_rad=0.2)
        heads.add(store.head_sha256())
    assert len(heads) == 3


def test_verify_command_prints_the_head_of_a_good_store(tmp_path: Path) -> None:
    path = tmp_path / "labels.db"
    _store(path)
    result = CliRunner().invoke(main, ["label", "verify", "--store", str(path)])
    assert result.exit_code == 0, result.output
    with LabelStore(path, read_only=True) as store:
        assert f"6 revisions in 3 chains match their hashes; head {store.head_sha256()}" in result.output


def test_an_exported_history_imports_into_a_store_that_verifies(tmp_path: Path) -> None:
    path = tmp_path / "labels.db"
    _store(path)
    with LabelStore(path) as store:
        store.export_json(tmp_path / "history.json")
    with LabelStore(tmp_path / "copy.db") as copy:
        report = copy.import_json(tmp_path / "history.json")
        assert report.imported == 6
        assert copy.verify().ok
    assert json.loads((tmp_path / "history.json").read_text())["revisions"][0]["revision"] == 1


def _runtime_imports(path: Path) -> set[str]:
    """Modules of sonarlab.labels a module imports when it runs (not under TYPE_CHECKING)."""
    tree = ast.parse(path.read_text())
    skipped: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            skipped.update(id(n) for b in node.body for n in ast.walk(b))
    found = set()
    for node in ast.walk(tree):
        module = node.module if isinstance(node, ast.ImportFrom) else None
        if module and id(node) not in skipped and module.startswith("sonarlab.labels."):
            found.add(module.rsplit(".", 1)[1])
    return found


def test_the_labels_modules_import_each_other_without_a_cycle() -> None:
    graph = {p.stem: _runtime_imports(p) for p in LABELS.glob("*.py")}
    assert "store" not in graph["transfer"]  # transfer uses the store's public revision API

    def visit(name: str, trail: tuple[str, ...]) -> None:
        assert name not in trail, f"import cycle: {' -> '.join((*trail, name))}"
        for dep in graph.get(name, ()):
            visit(dep, (*trail, name))

    for name in graph:
        visit(name, ())


def test_transfer_uses_no_private_name_of_the_store() -> None:
    text = (LABELS / "transfer.py").read_text()
    assert "store._" not in text
    assert "_REVISION_FIELDS" not in text


@pytest.mark.parametrize("sub", sorted(label_group.commands))
def test_every_label_command_has_an_example_and_is_in_the_readme(sub: str) -> None:
    result = CliRunner().invoke(main, ["label", sub, "--help"])
    assert f"sonarlab label {sub}" in result.output.split("Example", 1)[1]
    readme = (LABELS.parent.parent / "README.md").read_text(encoding="utf-8")
    assert f"\nsonarlab label {sub} " in readme
