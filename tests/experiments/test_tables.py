"""The experiments' metrics tables: a metric that does not apply reads "n/a" for people, nan for programs."""

from __future__ import annotations

import math

from arfic.experiments.paper import COLUMNS
from arfic.experiments.tables import rows_to_csv, rows_to_markdown
from arfic.report.html import _cell


def test_a_metric_that_does_not_apply_is_n_a_in_the_markdown_and_the_report():
    row = {c: None for c in COLUMNS} | {"rms_velocity_error": 4.02e-5, "xs_dev_in_band_max": math.nan}
    md = rows_to_markdown([row], ["rms_velocity_error", "xs_dev_in_band_max"]).splitlines()[-1]
    assert md == "| 4.02e-05 | n/a |"
    assert (_cell(math.nan), _cell(4.02e-5)) == ("n/a", "4.02e-05")
    assert rows_to_csv([row]).splitlines()[1].split(",")[COLUMNS.index("xs_dev_in_band_max")] == "nan"
