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


_NODE_STYLES = {"BS": "ks", "Bob": "g^", "Eve": "rv", "start": "bo", "end": "b*"}


def draw_scene(ax, nodes_m: dict) -> None:
    """A map panel's ground nodes (``{"BS": (north, east), "Bob": ..., "Eve": ..., "start": ...,
    "end": ...}``, any of them) in the paper's frame: x = north drawn to the right, y = east, as in
    the paper; equal scales, a light grid."""
    for name, pt in nodes_m.items():
        ax.plot(pt[0], pt[1], _NODE_STYLES[name], ms=9, label=name)
    ax.set_xlabel("x = north (m)")
    ax.set_ylabel("y = east (m)")
    ax.set_aspect("equal")
    ax.grid(True, alpha=0.3)


def draw_problem(ax, problem) -> None:
    """:func:`draw_scene` of a planning problem's nodes (``planning.PlanProblem``)."""
    p = problem
    draw_scene(
        ax, {"BS": p.bs_m, "Bob": p.bob_m, "Eve": p.eve_m, "start": p.start_m, "end": p.end_m}
    )
