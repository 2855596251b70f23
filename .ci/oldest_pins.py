"""Print pip requirements for the oldest releases pyproject.toml allows: each ``name>=X.Y[.Z]`` of the project's
dependencies becomes ``name~=X.Y.0`` (the latest patch release of the lower bound's minor release)."""

import re
import tomllib

with open("pyproject.toml", "rb") as fh:
    deps = tomllib.load(fh)["project"]["dependencies"]
pins = []
for dep in deps:
    match = re.fullmatch(r"([A-Za-z0-9_.-]+)>=([0-9]+)\.([0-9]+)(?:\.[0-9]+)?", dep)
    if match is None:
        raise SystemExit(f"pyproject dependency {dep!r} is not of the form name>=X.Y: add its oldest pin here")
    name, major, minor = match.groups()
    pins.append(f"{name}~={major}.{minor}.0")
print(" ".join(pins))
