"""arfic's controllers as code for other tools: a C99 library per scenario (:mod:`arfic.export.c`)."""
