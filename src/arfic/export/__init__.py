"""The controller and the plant leaving arfic: C sources and FMI units (issue 22)."""
