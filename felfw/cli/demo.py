"""felfw demo: the reference machine (RL-80, bucket-200) sim-in-the-loop through a work cycle."""

from __future__ import annotations

import typer

from felfw.errors import UserError


def register(app: typer.Typer) -> None:
    @app.command("demo")
    def demo_cmd() -> None:
        """Run the reference machine through a scripted work cycle and write a report folder."""
        raise UserError("the demo needs the plant simulator, which is not installed yet")
