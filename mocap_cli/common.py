"""What the ``mocap`` commands share: the consoles, the domain-error report and option types."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer
from rich.console import Console
from rich.text import Text
from typer.core import TyperGroup

from mocap_common.errors import DomainError

if TYPE_CHECKING:
    # The click that typer bundles; typer exports only a subclass of its Context.
    from typer._click import Context

console = Console()
err_console = Console(stderr=True)


def print_error(exc: DomainError) -> None:
    """Print a domain error on stderr as ``error (Kind): file:line: reason``, on one line."""
    # A Text, not markup: brackets in a file name or reason are printed as they are.
    message = Text.assemble(("error", "red"), f" ({exc.kind}): {exc}")
    err_console.print(message, highlight=False, soft_wrap=True)


class DomainErrorGroup(TyperGroup):
    """The root command group: a domain error of any command is printed and exits with 2.

    Handled here rather than only in ``main()`` so that ``CliRunner().invoke(app, ...)`` sees
    the same message and exit code as the console script.
    """

    def invoke(self, ctx: Context) -> Any:
        try:
            return super().invoke(ctx)
        except DomainError as exc:
            print_error(exc)
            raise typer.Exit(code=2) from exc


JsonOption = Annotated[bool, typer.Option("--json", help="Print JSON")]
FullJsonOption = Annotated[bool, typer.Option("--json", help="Print the full JSON")]
JsonOnlyOption = Annotated[bool, typer.Option("--json", help="Print JSON (the only output)")]

IndexOption = Annotated[Path, typer.Option("--index", help="The index bundle directory")]
SkeletonOption = Annotated[
    Path | None,
    typer.Option(
        "--skeleton",
        help="ASF skeleton of the AMC files (default: the .asf beside each; others ignore it)",
    ),
]
MotionSourcesArgument = Annotated[list[Path], typer.Argument(help="Motion files or folders")]
IndexLabelsOption = Annotated[Path | None, typer.Option(help="CSV with 'file' and a label column")]
IndexLabelColumnOption = Annotated[str, typer.Option(help="The label column of --labels")]
IndexTagsOption = Annotated[list[str] | None, typer.Option(help="Tag every clip (repeatable)")]

LibraryArgument = Annotated[Path, typer.Argument(help="Library folder (or its labels CSV)")]
LabelsCsvOption = Annotated[Path | None, typer.Option(help="Labels CSV with a 'file' column")]
ClassColumnOption = Annotated[str, typer.Option(help="Column holding the class")]
FilterOption = Annotated[
    list[str] | None, typer.Option("--filter", help="Keep rows with COLUMN=VALUE")
]

TrainingClipsArgument = Annotated[list[Path], typer.Argument(help="Training BVH clips")]
SynthModelOption = Annotated[
    Path, typer.Option("--model", help="Model file from `mocap synth train`")
]
CorrectionModelOption = Annotated[Path, typer.Option("--model", help="Model bundle")]
DefinitionOffsetsOption = Annotated[
    float,
    typer.Option(
        "--definition-offsets",
        min=0.0,
        max=2.0,
        help="Scale of the simulator's Kinect joint-definition offsets (1: as measured on MSR)",
    ),
]
