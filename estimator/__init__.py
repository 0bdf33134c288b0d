"""sunlit: the estimator (its pure core in :mod:`estimator.core`), the I/O, training, evaluation and the
root of the ``sunlit`` command line."""


def package_version() -> str:
    """The installed sunlit version ("0+unknown" when run from a source tree that was never installed)."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("sunlit")
    except PackageNotFoundError:
        return "0+unknown"
