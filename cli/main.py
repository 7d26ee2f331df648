"""The ``huron-data`` command line: a thin click layer over the library.

Sub-commands live in ``cli/cmd_<name>.py`` and are imported only when invoked,
so ``huron-data --help`` stays fast and converting never imports torch.
"""

from __future__ import annotations

import errno
import importlib
import importlib.util
import sys
from collections.abc import Sequence
from typing import Any, NoReturn

import click

from cli.options import flag_for, say
from huron_data import __version__
from huron_data._lazy import skip_pandas_probe
from huron_data.errors import HuronError, Message, UsageError, message_of
from huron_data.stage import OptionError

# command name -> module defining a click command called ``command``
COMMANDS = {
    "demo": "cli.cmd_demo",
    "convert": "cli.cmd_convert",
    "info": "cli.cmd_info",
    "validate": "cli.cmd_validate",
    "calibrate": "cli.cmd_calibrate",
    "simulate": "cli.cmd_simulate",
    "synth": "cli.cmd_synth",
    "pedestrians": "cli.cmd_pedestrians",
    "tags": "cli.cmd_tags",
    "chain": "cli.cmd_chain",
    "graph": "cli.cmd_graph",
    "plot": "cli.cmd_plot",
    "export": "cli.cmd_export",
    "view": "cli.cmd_view",
}


class LazyGroup(click.Group):
    """A group whose sub-commands are imported on first use."""

    def list_commands(self, ctx: click.Context) -> list[str]:
        return [name for name, mod in COMMANDS.items() if importlib.util.find_spec(mod) is not None]

    def get_command(self, ctx: click.Context, name: str) -> click.Command | None:
        mod = COMMANDS.get(name)
        if mod is None or importlib.util.find_spec(mod) is None:
            return None
        command: click.Command = importlib.import_module(mod).command
        return command

    def invoke(self, ctx: click.Context) -> Any:
        skip_pandas_probe()  # a sub-command runs (--help and --version never get here)
        try:
            return super().invoke(ctx)
        except OptionError as err:
            command = self._invoked(ctx)
            flag = flag_for(command, err.option) if command is not None else err.option
            raise UsageError(f"{flag}: {say(err.problem, command)}") from err
        except HuronError as err:
            message = message_of(err)
            if isinstance(message, Message):  # the option hints of the message, as this command's flags
                err.args = (say(message, self._invoked(ctx)),)
            raise

    def _invoked(self, ctx: click.Context) -> click.Command | None:
        name = ctx.invoked_subcommand or (ctx.protected_args[0] if getattr(ctx, "protected_args", None) else None)
        return self.get_command(ctx, name) if name else None


@click.group(cls=LazyGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="huron-data")
def cli() -> None:
    """Dataset toolkit and format converter for social robot navigation (HuRoN)."""


def main(argv: Sequence[str] | None = None) -> NoReturn:
    """Entry point: user errors become one line on stderr (exit 1 data, 2 usage), never a traceback."""
    try:
        cli.main(args=argv, prog_name="huron-data", standalone_mode=False)
    except click.exceptions.Abort:
        click.echo("huron-data: interrupted", err=True)
        sys.exit(130)
    except click.ClickException as err:
        err.show()
        sys.exit(err.exit_code)
    except HuronError as err:
        click.echo(f"huron-data: error: {err}", err=True)
        sys.exit(err.exit_code)
    except OSError as err:
        if err.errno not in (errno.ENOSPC, errno.EDQUOT):
            raise
        # the write sites say which path and how much space; this is the net under any they miss
        where = f" writing {err.filename}" if err.filename else ""
        click.echo(f"huron-data: error: no space left on the device{where}; free space and re-run", err=True)
        sys.exit(1)
    except KeyboardInterrupt:
        click.echo("huron-data: interrupted", err=True)
        sys.exit(130)
    sys.exit(0)


if __name__ == "__main__":
    main()
