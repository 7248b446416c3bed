"""Test-only fixtures: highD-format recordings written by the tests (scripted cut-ins with known parameters;
highway-env multi-lane traffic exported in the highD format). Not part of the package."""
