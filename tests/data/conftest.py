from __future__ import annotations

import pytest

from semnav.config import RootConfig, load_config


@pytest.fixture(scope="session")
def cfg() -> RootConfig:
    return load_config()
