"""Specifications of the one manifest check (mmots._manifest) that every saved-directory loader calls."""

import json

import pytest

from mmots._fs import file_sha256
from mmots._manifest import check_listed_files, load_manifest


def _dir(tmp_path, manifest):
    (tmp_path / "a.bin").write_bytes(b"a")
    if manifest is not None:
        (tmp_path / "manifest.json").write_text(
            manifest if isinstance(manifest, str) else json.dumps(manifest)
        )
    return tmp_path


def test_no_manifest_is_none_and_the_loader_decides(tmp_path):
    assert load_manifest(_dir(tmp_path, None), "model") is None


@pytest.mark.parametrize(("text", "match"), [("{", "is unreadable"), ("[1]", "is not a JSON object")])
def test_a_broken_manifest_is_one_line_naming_it(tmp_path, text, match):
    with pytest.raises(ValueError, match=rf"^team: '.*manifest\.json' {match}"):
        load_manifest(_dir(tmp_path, text), "team")


def test_listed_files_are_checked_and_required_ones_must_be_listed(tmp_path):
    root = _dir(tmp_path, None)
    good = {"a.bin": file_sha256(root / "a.bin")}
    check_listed_files(root, "model", good, ["a.bin"])
    with pytest.raises(ValueError, match=r"^model: .* does not cover b\.bin \(no SHA-256 under files\)$"):
        check_listed_files(root, "model", good, ["a.bin", "b.bin"])
    with pytest.raises(ValueError, match=r"a\.bin' is corrupt or was edited"):
        check_listed_files(root, "model", {"a.bin": "0" * 64})
    with pytest.raises(ValueError, match=r"c\.bin' is missing \(listed in manifest\.json\)"):
        check_listed_files(root, "model", {**good, "c.bin": "0" * 64})
    with pytest.raises(ValueError, match=r"sha256 is not an object of SHA-256 strings"):
        check_listed_files(root, "policies", {"a.bin": 1}, key="sha256")
