import os

import pytest

# The committed schema and registry tests assume only what this repository registers; tests that
# need installed plugins enable autoloading themselves.
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
EXAMPLES = os.path.join(ROOT, "examples")


@pytest.fixture
def example():
    def path(name: str) -> str:
        return os.path.join(EXAMPLES, name)

    return path
