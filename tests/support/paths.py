"""Where the project, the tests and their fixture files are, wherever a test module sits in the tree."""

from __future__ import annotations

from pathlib import Path

TESTS_DIR = Path(__file__).resolve().parents[1]
PROJECT_ROOT = TESTS_DIR.parent
DATA_DIR = TESTS_DIR / "data"  # fixture files: small_arm.bvh, malformed/, rigs/
MALFORMED_DIR = DATA_DIR / "malformed"
RIGS_DIR = DATA_DIR / "rigs"
README = PROJECT_ROOT / "README.md"
