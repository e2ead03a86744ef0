"""Every study of ``hybrid-em study NAME``, by name, and :func:`run_study`.

The studies of Section VI and beyond it, one module per family:

- :mod:`~hybrid_em.studies.power_profiles`: beta0, beta1, resistance, saturation-windmilling
  (Figs. 7, 8, 11);
- :mod:`~hybrid_em.studies.convergence`: tolerance, penalty-interval, horizon (Figs. 12-14);
- :mod:`~hybrid_em.studies.robustness`: battery-mass, altitude, airspeed (Figs. 15-17);
- :mod:`~hybrid_em.studies.nlp_vs_admm`: monte-carlo (Section VI-C);
- :mod:`~hybrid_em.studies.battery_sizing`: battery-sizing;
- :mod:`~hybrid_em.studies.disturbed_flights`: disturbed-flights.

What a study is made of (options, cases, assembly) is :mod:`hybrid_em.studies.study`.
"""

from __future__ import annotations

from pathlib import Path

from . import (
    battery_sizing,
    convergence,
    disturbed_flights,
    nlp_vs_admm,
    power_profiles,
    robustness,
)
from .campaign import CampaignSettings, run_campaign, write_json
from .study import Study, StudyOptions, StudyOutput, write_csv

STUDIES: dict[str, Study] = {s.name: s for family in (
    power_profiles, convergence, robustness, nlp_vs_admm, battery_sizing, disturbed_flights)
    for s in family.STUDIES}


def run_study(name: str, out_dir: str | Path, options: StudyOptions | None = None,
              settings: CampaignSettings | None = None) -> StudyOutput:
    """Run a study's campaign under ``out_dir`` and write NAME.csv, NAME.json and NAME.png."""
    from . import figures

    options = options or StudyOptions()
    study = STUDIES.get(name)
    if study is None:
        raise KeyError(f"study={name!r}: must be one of {list(STUDIES)}")
    out = Path(out_dir)
    cases = study.cases(options)
    report = run_campaign(cases, out, settings, desc=name)
    rows, summary, fig = study.assemble(cases, report, options)
    summary = {"study": name, "title": study.title, "options": vars(options).copy(),
               "cases": len(cases), "ran": report.ran, "skipped": report.skipped,
               "failed": report.failed, "wall_time_s": report.wall_time_s, **summary}
    paths = {"table": out / f"{name}.csv", "summary": out / f"{name}.json",
             "figure": out / f"{name}.png"}
    write_csv(paths["table"], rows)
    write_json(paths["summary"], summary)
    figures.save(fig, paths["figure"])
    return StudyOutput(name, rows, summary, fig, report, paths)
