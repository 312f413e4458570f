"""The project's framework: what every package of cbharl builds on (see the package's description)."""
