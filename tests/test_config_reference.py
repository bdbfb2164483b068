"""The configuration references in docs/ list every key with its built-in default."""

from pathlib import Path

import pytest

from sitl.config import SitlConfig
from smlc_rover.service.config import ServiceConfig
from smlc_rover.settings import key_table

DOCS = Path(__file__).resolve().parents[1] / "docs"


@pytest.mark.parametrize("page, config", [("configuration.md", ServiceConfig), ("sitl.md", SitlConfig)])
def test_every_key_and_its_default_is_in_the_reference(page, config):
    table = key_table(config())
    assert table in (DOCS / page).read_text(), (
        f"docs/{page}'s key table is stale: paste smlc_rover.settings.key_table({config.__name__}())"
    )
    assert "| `limits.max_speed` | `50.0` |" in key_table(ServiceConfig())  # dotted, TOML-valued
    assert "| `mavlink.signing_key_file` | unset |" in key_table(ServiceConfig())
