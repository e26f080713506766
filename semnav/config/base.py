"""Base class for every config section: frozen, and unknown keys are errors."""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict


class Section(BaseModel):
    """A frozen config block that forbids extra keys (a typo is an error, not a silent default)."""

    model_config = ConfigDict(frozen=True, extra="forbid", validate_default=True)
