"""The paper's figures: ``groundstation figures NAME``, one module per figure set."""


def pyplot():
    """matplotlib's pyplot on the Agg backend (PNG files, no display), imported by the function
    that draws: ``figures NAME --help`` imports neither matplotlib nor numpy."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save(fig, path, *, dpi: int) -> None:
    """Lay the figure out, write it as a PNG and free it."""
    fig.tight_layout()
    fig.savefig(path, dpi=dpi)
    pyplot().close(fig)
