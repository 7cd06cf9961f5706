"""The building blocks of every YAML schema (``hqp.config.scenario`` and each task's ``Config``).

One strict base: an unknown key is an error, nothing is coerced (``"700"`` is not a number),
a loaded value is frozen. Pydantic only: importing this module loads nothing else of the
project's.
"""

from __future__ import annotations

from typing import Annotated

from pydantic import BaseModel, ConfigDict, Field

Finite = Annotated[float, Field(allow_inf_nan=False)]
Positive = Annotated[float, Field(gt=0.0, allow_inf_nan=False)]
NonNegative = Annotated[float, Field(ge=0.0, allow_inf_nan=False)]
Vec3 = Annotated[list[Finite], Field(min_length=3, max_length=3)]


class Strict(BaseModel):
    """Base of every schema model: unknown keys are errors, values are not coerced."""

    model_config = ConfigDict(extra="forbid", strict=True, frozen=True)
