"""arfic's controller and plant as code for other tools: a C99 library per scenario (:mod:`arfic.export.c`),
the true plant in C (:mod:`arfic.export.plant_c`) and FMI units of either (:mod:`arfic.export.fmu`)."""
