"""The distribution's version (placeholder until the simulator room's version module lands)."""

from importlib.metadata import PackageNotFoundError, version


def package_version() -> str:
    try:
        return version("ema-phm")
    except PackageNotFoundError:  # pragma: no cover - not installed
        return "0+unknown"


__version__ = package_version()
