"""The installed package's version, without importing the simulator (``phm --version`` stays fast)."""

from __future__ import annotations

from importlib.metadata import PackageNotFoundError, version

__all__ = ["DISTRIBUTION", "package_version", "__version__"]

#: The distribution that ships ``simulator`` and ``phm`` (pyproject.toml).
DISTRIBUTION = "ema-phm"


def package_version() -> str:
    """Version of the installed ``ema-phm`` distribution, "0+unknown" if it is not installed."""
    try:
        return version(DISTRIBUTION)
    except PackageNotFoundError:
        return "0+unknown"


__version__ = package_version()
