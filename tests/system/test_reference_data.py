"""The reference data in tests/data are the copies recorded in tests/data/README.md: every file is
hashed and compared with the SHA-256 table there, and no file is unlisted."""

import hashlib
import re

from conftest import DATA

# The copies' SHA-256 (tests/data/README.md, copy column). Kept here as well so
# that editing a data file and its README line together still fails.
SHA256 = {
    "default_reduced.csv": "bf8b35b83a198abf844fe9d663a14ed682ce9bc55f2c2375832d32c39c0cca00",
    "default_full.csv": "4b8ff2daff72e6c1a23366d026c353fdfe4045e7fd056e4860c680621bcdd55f",
    "default_reduced_consistent.csv": "52a00e836149438ae026fbee3b7c7a6f42256ae493fccf12126cffe20b8d80b7",
    "energy_check_full.csv": "6548897ab7ee2b0b4ec84fa2ba34191948bd855847de53baa30a4d22bf318824",
    "cdpm_reference_G1.csv": "1da5dd7265afd4cd190e3c28f34dffaeee3de084588966c47cd57f3c3ad3f4ca",
}


def readme_hashes():
    """file -> the last SHA-256 on its README line (the copy's)."""
    out = {}
    for line in (DATA / "README.md").read_text().splitlines():
        names = re.findall(r"`([\w.]+\.csv)`", line)
        hashes = re.findall(r"\b[0-9a-f]{64}\b", line)
        if len(names) == 1 and hashes:
            out[names[0]] = hashes[-1]
    return out


def test_every_reference_file_has_its_recorded_sha256():
    files = sorted(p.name for p in DATA.iterdir() if p.is_file() and p.name != "README.md")
    assert files == sorted(SHA256), f"unlisted or missing data files: {set(files) ^ set(SHA256)}"
    for name in files:
        digest = hashlib.sha256((DATA / name).read_bytes()).hexdigest()
        assert digest == SHA256[name], f"{name}: SHA-256 {digest}, recorded {SHA256[name]}"


def test_readme_records_the_same_hashes():
    assert readme_hashes() == SHA256
